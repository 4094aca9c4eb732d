"""Driving a running :class:`arena.pipeline.Pipeline` from the end-to-end tests, through its HTTP API. The
waits are helpers.wait_until with ``check=pipe.check_alive``, so they fail at once if a part dies."""

from __future__ import annotations

import queue
import time

from helpers import wait_until

from arena.pipeline import Pipeline
from wire import codecs, keys
from wire.subscriber import subscribe


def start_next_trial(pipe: Pipeline, session_id: int, timeout: float = 60.0) -> dict:
    """Start the session's next trial, retrying while the service refuses (409: a part is still joining)."""
    refusals = [""]

    def attempt() -> dict | None:
        try:
            return pipe.api.post(f"/api/sessions/{session_id}/trials")
        except RuntimeError as exc:
            if "HTTP 409" not in str(exc):
                raise
            refusals.append(str(exc))
            return None

    return wait_until(attempt, timeout, f"session {session_id} to accept a trial", period=0.5,
                      check=pipe.check_alive, detail=lambda: f"last refusal: {refusals[-1]}")


def finished_trials(pipe: Pipeline, session_id: int) -> list[dict] | None:
    """The session's trials once its plan is complete and none is running; None before. The session is read
    first: its ``next_slot`` is null while the last slot runs, and trials read before it could miss a trial the
    service started in between (a session judged finished one trial short)."""
    planned_out = pipe.api.get(f"/api/sessions/{session_id}")["next_slot"] is None
    trials = pipe.api.get(f"/api/sessions/{session_id}/trials")
    if planned_out and all(t["outcome"] for t in trials):
        return trials
    return None


def command_inbox(session, ns: str) -> queue.Queue:
    """(receive time, v, w) of every cmd_vel robot ``ns`` gets."""
    inbox: queue.Queue = queue.Queue()
    subscribe(session, keys.cmd_vel(ns), codecs.decode_twist, lambda k, t: inbox.put((time.monotonic(), *t)))
    return inbox


def first_stop_after(inbox: queue.Queue, t0: float, timeout: float = 3.0, still: float | None = None) -> float:
    """Seconds from ``t0`` to the first zero Twist received after it (``still``: the first (t, v, w) with both
    speeds under it, e.g. the simulator's truth at rest)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            t, v, w = inbox.get(timeout=0.1)
        except queue.Empty:
            continue
        at_rest = v == 0.0 and w == 0.0 if still is None else abs(v) < still and abs(w) < still
        if t >= t0 and at_rest:
            return t - t0
    raise AssertionError("the robot was never told to stop" if still is None else "the robot never came to rest")
