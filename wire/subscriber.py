"""Subscribers that survive bad input.

A malformed payload (garbage, truncated, wrong type, or over its key's size cap from :mod:`wire.limits`,
refused before decoding) on any key is counted and logged once per key with the reason; it never raises into
Zenoh's callback thread, never blocks the subscriber, never crashes the process. A failing user callback is
logged in one line the first time per key, then at most once per :data:`ERROR_SUMMARY_PERIOD` as a count:
a bad message repeated at 30 Hz must not flood the log with tracebacks.
"""

from __future__ import annotations

import json
import logging
import threading
import time
import traceback
from collections import Counter
from collections.abc import Callable
from typing import Any

import zenoh

from wire.codecs import DecodeError
from wire.limits import MAX_JSON_BYTES, MAX_JSON_DEPTH, json_depth, max_payload

log = logging.getLogger(__name__)

ERROR_SUMMARY_PERIOD = 30.0  # s between two log lines about one key's failing callback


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


class CallbackErrors:
    """Rate-limited log of failing callbacks per key, one line each, no traceback: the first failure, then at
    most one line per ``period`` (written at the first failure after it) with how many failed since."""

    def __init__(self, period: float = ERROR_SUMMARY_PERIOD, clock=time.monotonic) -> None:
        self.period, self.clock = period, clock
        self._lock = threading.Lock()
        self._since: dict[str, tuple[float, int]] = {}  # key -> (when it was last logged, failures since)

    def record(self, key: str, exc: BaseException) -> None:
        now = self.clock()
        with self._lock:
            logged, unlogged = self._since.get(key, (None, 0))
            due = logged is None or now - logged >= self.period
            self._since[key] = (now, 0) if due else (logged, unlogged + 1)
        if not due:
            return
        frame = traceback.extract_tb(exc.__traceback__)[-1] if exc.__traceback__ else None
        where = f" at {frame.filename}:{frame.lineno}" if frame else ""
        what = f"{type(exc).__name__}: {str(exc)[:200]}{where}"
        if logged is None:
            log.error("callback for %s failed: %s (further failures on this key are summarised)", key, what)
        else:
            log.error("callback for %s failed %d more times in %.0f s; latest: %s", key, unlogged + 1,
                      now - logged, what)


CALLBACK_ERRORS = CallbackErrors()


def decode_json(payload: bytes) -> Any:
    """A JSON value, refused (DecodeError) over :data:`MAX_JSON_BYTES` or nested deeper than
    :data:`MAX_JSON_DEPTH`, both checked before parsing."""
    data = bytes(payload)
    if len(data) > MAX_JSON_BYTES:
        raise DecodeError(f"JSON of {len(data)} bytes is over the cap of {MAX_JSON_BYTES}")
    depth = json_depth(data)
    if depth > MAX_JSON_DEPTH:
        raise DecodeError(f"JSON nested {depth} deep, over the cap of {MAX_JSON_DEPTH}")
    try:
        return json.loads(data)
    except (ValueError, UnicodeDecodeError) as exc:
        raise DecodeError(f"not JSON: {exc}") from None


def subscribe(session: zenoh.Session, key: str, decoder: Callable[[bytes], Any],
              callback: Callable[[str, Any], None], counter: MalformedCounter = MALFORMED,
              errors: CallbackErrors = CALLBACK_ERRORS) -> zenoh.Subscriber:
    """Declare a subscriber on ``key`` that hands ``callback(actual_key, decoded)`` only valid messages, none
    over ``key``'s size cap (:func:`wire.limits.max_payload`)."""
    cap = max_payload(key)

    def on_sample(sample: zenoh.Sample) -> None:
        actual = str(sample.key_expr)
        size = len(sample.payload)
        if size > cap:
            counter.record(actual, f"payload of {size} bytes is over the cap of {cap} for {key}")
            return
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
        except Exception as exc:
            errors.record(actual, exc)

    return session.declare_subscriber(key, on_sample)


def subscribe_namespaced(session: zenoh.Session, key: str, namespace: Callable[[str], str | None],
                         admits: Callable[[str], bool], decoder: Callable[[bytes], Any],
                         deliver: Callable[[str, Any], None], counter: MalformedCounter = MALFORMED,
                         errors: CallbackErrors = CALLBACK_ERRORS) -> zenoh.Subscriber:
    """A wildcard subscriber over robots (``**/scan``, ``arena/**/agent/status``) that hands ``deliver(ns,
    decoded)`` the messages of admitted namespaces only. ``namespace`` reads the robot namespace from the key
    (None: no valid one, e.g. :func:`wire.keys.ros_namespace`) before the payload is decoded, so a message of a
    namespace nobody follows costs a string test; a malformed payload of a followed one is counted as
    :func:`subscribe` counts it."""

    def on_payload(actual: str, payload: bytes) -> None:
        ns = namespace(actual)
        if ns is None or not admits(ns):
            return
        try:
            value = decoder(payload)
        except DecodeError as exc:
            counter.record(actual, str(exc))
            return
        deliver(ns, value)

    return subscribe(session, key, bytes, on_payload, counter, errors)
