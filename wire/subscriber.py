"""Subscribers that survive bad input.

A malformed payload (garbage, truncated, wrong type) on any key is counted and logged once per key with
the reason; it never raises into Zenoh's callback thread, never blocks the subscriber, never crashes the
process. A failing user callback is treated the same way.
"""

from __future__ import annotations

import json
import logging
import threading
from collections import Counter
from collections.abc import Callable
from typing import Any

import zenoh

from wire.codecs import DecodeError

log = logging.getLogger(__name__)


class MalformedCounter:
    """Process-wide tally of rejected payloads per key (reported in each process's status)."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self.counts: Counter[str] = Counter()

    def record(self, key: str, reason: str) -> None:
        with self._lock:
            self.counts[key] += 1
            first = self.counts[key] == 1
        if first:
            log.warning("malformed payload on %s: %s (further ones on this key are counted silently)", key, reason)

    def total(self) -> int:
        with self._lock:
            return sum(self.counts.values())

    def snapshot(self) -> dict[str, int]:
        with self._lock:
            return dict(self.counts)


MALFORMED = MalformedCounter()


def decode_json(payload: bytes) -> Any:
    try:
        return json.loads(bytes(payload))
    except (ValueError, UnicodeDecodeError) as exc:
        raise DecodeError(f"not JSON: {exc}") from None


def subscribe(session: zenoh.Session, key: str, decoder: Callable[[bytes], Any],
              callback: Callable[[str, Any], None], counter: MalformedCounter = MALFORMED) -> zenoh.Subscriber:
    """Declare a subscriber on ``key`` that hands ``callback(actual_key, decoded)`` only valid messages."""

    def on_sample(sample: zenoh.Sample) -> None:
        actual = str(sample.key_expr)
        try:
            value = decoder(sample.payload.to_bytes())
        except DecodeError as exc:
            counter.record(actual, str(exc))
            return
        except Exception as exc:  # a decoder bug must not take the subscriber down either
            counter.record(actual, f"{type(exc).__name__}: {exc}")
            return
        try:
            callback(actual, value)
        except Exception:
            log.exception("callback for %s failed", actual)

    return session.declare_subscriber(key, on_sample)
