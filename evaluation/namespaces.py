"""Which robot namespaces the service follows, and an LRU map that keeps their state bounded.

The runner's wildcard subscribers hear every namespace on the mesh; any process can make up thousands, and
each would cost a robot state, a live-hub entry and bytes in every browser's stream. So only the
namespaces of a configured robot (``arena serve --robot NS``, and always the default ``""`` of the embedded
demo), of a stored session, or named to :meth:`TrackedNamespaces.track` are followed. A message from any
other is dropped before anything is kept for its namespace: counted, and logged at most once a minute.
"""

from __future__ import annotations

import itertools
import logging
import threading
import time
from collections import OrderedDict
from collections.abc import Callable, Iterable
from typing import Generic, TypeVar

from wire import keys

log = logging.getLogger(__name__)

LOG_EVERY = 60.0  # s between log lines about dropped messages

V = TypeVar("V")


class TrackedNamespaces:
    """The followed namespaces; :meth:`admits` is called for every message, from any thread, so it reads one
    frozenset (replaced whole on change) and bumps an atomic counter."""

    def __init__(self, configured: Iterable[str] = ()) -> None:
        self.configured = frozenset({"", *(keys.check_namespace(ns) for ns in configured)})
        self._sessions: frozenset[str] = frozenset()
        self._named: frozenset[str] = frozenset()
        self._allowed = self.configured
        self._lock = threading.Lock()  # serialises changes, never taken by admits
        self._dropped = itertools.count()
        self._dropped_n = 0
        self._logged_at = -LOG_EVERY

    def admits(self, ns: str) -> bool:
        if ns in self._allowed:
            return True
        self._dropped_n = next(self._dropped) + 1
        now = time.monotonic()
        if now - self._logged_at >= LOG_EVERY:
            self._logged_at = now
            log.warning("dropping messages of robot namespaces no session or --robot names (e.g. %r; %d so far)",
                        ns, self._dropped_n)
        return False

    @property
    def dropped(self) -> int:
        """Messages dropped so far for coming from a namespace that is not followed."""
        return self._dropped_n

    def track(self, ns: str) -> bool:
        """Follow ``ns`` from now on; True if it was not followed before."""
        ns = keys.check_namespace(ns)
        with self._lock:
            if ns in self._allowed:
                return False
            self._named |= {ns}
            self._allowed = self.configured | self._sessions | self._named
            return True

    def set_sessions(self, namespaces: Iterable[str]) -> set[str]:
        """The stored sessions' namespaces (read again from the store now and then); returns the new ones."""
        with self._lock:
            before = self._allowed
            self._sessions = frozenset(namespaces)
            self._allowed = self.configured | self._sessions | self._named
            return set(self._allowed - before)


class LruMap(OrderedDict, Generic[V]):
    """Per-namespace state, least recently touched first; :meth:`touch` on every message. Over ``limit``
    entries, the least recent one that ``evictable`` allows is dropped (``on_evict`` is told)."""

    def __init__(self, limit: int, evictable: Callable[[V], bool] = lambda _: True,
                 on_evict: Callable[[str], None] = lambda _: None) -> None:
        super().__init__()
        if limit < 1:
            raise ValueError(f"the namespace limit must be at least 1, got {limit}")
        self.limit, self.evictable, self.on_evict = limit, evictable, on_evict

    def touch(self, ns: str, make: Callable[[], V]) -> tuple[V, bool]:
        """The entry of ``ns`` (created if missing), now the most recent; and whether it was created."""
        value = self.get(ns)
        if value is not None:
            self.move_to_end(ns)
            return value, False
        self[ns] = value = make()
        if len(self) > self.limit:
            victim = next((k for k, v in self.items() if k != ns and self.evictable(v)), None)
            if victim is not None:
                del self[victim]
                self.on_evict(victim)
        return value, True
