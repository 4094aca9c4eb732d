"""Trial data into the store from one thread, in batches, so Zenoh callbacks never wait on the database.

Poses and messages are queued as they arrive and inserted every ``flush_interval`` (~100 ms), every
trial's in one transaction (one commit, whatever the number of robots).
Finishing a trial goes through the same queue: everything queued for the trial before it is
written first, so a trial's samples are complete when it closes (the store refuses samples for a
finished trial). A failing insert is logged and counted, never fatal: the runner keeps running trials.
A raw message over its type's size cap (:mod:`wire.limits`) is refused and counted (``refused``): the
subscribers already refuse such payloads, this keeps any other path from filling the data folder.
A record queued after its trial's finish (a camera frame, handed over outside the runner's lock, may race
the trial's end) is dropped and counted (``late``), never an insert that fails.
"""

from __future__ import annotations

import logging
import queue
import threading
import time
from collections import defaultdict
from concurrent.futures import Future
from dataclasses import dataclass, field
from typing import Any

from evaluation.models import Outcome
from evaluation.schemas import Message, Sample, TrialOut
from evaluation.store import Store
from wire.limits import DEFAULT_BYTES, MAX_BYTES

log = logging.getLogger(__name__)


@dataclass
class _Finish:
    trial_id: int
    outcome: Outcome
    actor: str
    metrics: dict[str, Any]
    detail: dict[str, Any]
    events: list[tuple[str, dict[str, Any]]]  # (kind, detail) logged just before the trial closes
    done: Future = field(default_factory=Future)


@dataclass
class _Event:
    trial_id: int
    kind: str
    detail: dict[str, Any]


_STOP = object()
CLOSED_KEPT = 1000  # finished trial ids remembered to drop their late records


class TrialWriter:
    def __init__(self, store: Store, flush_interval: float = 0.1, max_pending: int = 5000) -> None:
        if not flush_interval > 0:
            raise ValueError(f"flush interval must be > 0 s, got {flush_interval}")
        self.store, self.flush_interval, self.max_pending = store, flush_interval, max_pending
        self._queue: queue.SimpleQueue = queue.SimpleQueue()
        self._samples: dict[int, list[Sample]] = defaultdict(list)
        self._messages: dict[int, list[Message]] = defaultdict(list)
        self._pending = 0
        self._refused_lock = threading.Lock()  # message() runs on any Zenoh thread
        self._refused_topics: set[str] = set()
        self._closed: dict[int, None] = {}  # the last CLOSED_KEPT finished trial ids, oldest first
        self.stored_samples = self.stored_messages = self.failed = self.refused = self.late = 0
        self._thread = threading.Thread(target=self._run, name="trial-writer", daemon=True)
        self._thread.start()

    # --- producers (any thread) -----------------------------------------------------------------------

    def sample(self, trial_id: int, sample: Sample) -> None:
        self._queue.put((trial_id, sample))

    def message(self, trial_id: int, message: Message) -> None:
        """Queue a raw message; one over its type's size cap is refused (counted, logged once per topic)."""
        cap = MAX_BYTES.get(message.msgtype, DEFAULT_BYTES)
        if len(message.data) > cap:
            with self._refused_lock:
                self.refused += 1
                first = message.topic not in self._refused_topics
                self._refused_topics.add(message.topic)
            if first:
                log.warning("refused to store a %d-byte %s of trial %d: over the cap of %d bytes (further ones on "
                            "this topic are counted silently)", len(message.data), message.topic, trial_id, cap)
            return
        self._queue.put((trial_id, message))

    def event(self, trial_id: int, kind: str, detail: dict[str, Any]) -> None:
        """Log an event on the trial after what was queued for it (actor ``runner``)."""
        self._queue.put(_Event(trial_id, kind, detail))

    def finish(self, trial_id: int, outcome: Outcome, *, actor: str, metrics: dict[str, Any],
               detail: dict[str, Any] | None = None,
               events: list[tuple[str, dict[str, Any]]] | None = None) -> Future[TrialOut]:
        """Close the trial after what was queued for it; the future holds the finished trial."""
        item = _Finish(trial_id, outcome, actor, metrics, detail or {}, events or [])
        self._queue.put(item)
        return item.done

    def close(self, timeout: float = 10.0) -> None:
        """Write what is queued, then stop the thread."""
        self._queue.put(_STOP)
        self._thread.join(timeout)

    # --- the writer thread ----------------------------------------------------------------------------

    def _run(self) -> None:
        deadline = time.monotonic() + self.flush_interval
        while True:
            try:
                item = self._queue.get(timeout=max(0.0, deadline - time.monotonic()))
            except queue.Empty:
                item = None
            if item is _STOP:
                self._flush()
                return
            if isinstance(item, _Finish):
                self._flush()
                self._close_trial(item)
                self._closed[item.trial_id] = None
                if len(self._closed) > CLOSED_KEPT:
                    del self._closed[next(iter(self._closed))]
            elif isinstance(item, _Event):
                self._flush()
                self._log_event(item)
            elif item is not None:
                trial_id, record = item
                if trial_id in self._closed:
                    self.late += 1
                else:
                    (self._samples if isinstance(record, Sample) else self._messages)[trial_id].append(record)
                    self._pending += 1
            if self._pending >= self.max_pending or time.monotonic() >= deadline:
                self._flush()
                deadline = time.monotonic() + self.flush_interval

    def _flush(self) -> None:
        samples, messages = self._samples, self._messages
        if not (samples or messages):
            return
        self._samples, self._messages, self._pending = defaultdict(list), defaultdict(list), 0
        try:  # one commit for every trial
            stored = self.store.append_batch(samples, messages)
        except Exception:  # e.g. a trial closed elsewhere: store the others trial by trial
            log.debug("batch insert failed; inserting trial by trial", exc_info=True)
        else:
            self.stored_samples += stored[0]
            self.stored_messages += stored[1]
            return
        for trial_id, rows in samples.items():
            self.stored_samples += self._insert(self.store.append_samples, trial_id, rows, "samples")
        for trial_id, rows in messages.items():
            self.stored_messages += self._insert(self.store.append_messages, trial_id, rows, "messages")

    def _insert(self, append, trial_id: int, rows: list, what: str) -> int:
        try:
            return append(trial_id, rows)
        except Exception:  # a database hiccup must not stop the trials; the loss is counted and logged
            self.failed += len(rows)
            log.exception("could not store %d %s of trial %d", len(rows), what, trial_id)
            return 0

    def _log_event(self, item: _Event) -> None:
        try:
            self.store.add_event(item.kind, "runner", trial_id=item.trial_id, detail=item.detail)
        except Exception:  # as with samples: logged, never fatal
            log.exception("could not log event %s of trial %d", item.kind, item.trial_id)

    def _close_trial(self, item: _Finish) -> None:
        if not item.done.set_running_or_notify_cancel():
            return
        try:
            for kind, detail in item.events:
                self.store.add_event(kind, item.actor, trial_id=item.trial_id, detail=detail)
            trial = self.store.finish_trial(item.trial_id, item.outcome, actor=item.actor, **item.metrics,
                                            **item.detail)
        except Exception as exc:
            log.exception("could not finish trial %d as %s", item.trial_id, item.outcome.value)
            item.done.set_exception(exc)
        else:
            item.done.set_result(trial)
