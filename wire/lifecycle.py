"""Clean shutdown for long-running Zenoh processes.

A process with a callback subscriber and no explicit ``session.close()`` can hang at exit, so every node
waits on :class:`Shutdown` and closes its session (after its last words, e.g. a zero Twist) on SIGINT or
SIGTERM.
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Callable


class Shutdown:
    """Set on SIGINT/SIGTERM; ``wait()`` blocks the main thread until then."""

    def __init__(self, install: bool = True) -> None:
        self._event = threading.Event()
        self._hooks: list[Callable[[], None]] = []
        if install and threading.current_thread() is threading.main_thread():
            signal.signal(signal.SIGINT, self._on_signal)
            signal.signal(signal.SIGTERM, self._on_signal)

    def _on_signal(self, signum, frame) -> None:
        self._event.set()

    def request(self) -> None:
        self._event.set()

    @property
    def requested(self) -> bool:
        return self._event.is_set()

    def wait(self, timeout: float | None = None) -> bool:
        return self._event.wait(timeout)

    def on_exit(self, hook: Callable[[], None]) -> None:
        """Run ``hook`` (last in, first out) when :meth:`run_hooks` is called at the end of the process."""
        self._hooks.append(hook)

    def run_hooks(self) -> None:
        while self._hooks:
            hook = self._hooks.pop()
            try:
                hook()
            except Exception:  # shutdown must finish even if one hook fails
                import logging

                logging.getLogger(__name__).exception("shutdown hook failed")
