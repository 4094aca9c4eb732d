"""Driving a running :class:`arena.pipeline.Pipeline` from the end-to-end tests, through its HTTP API. The
waits are helpers.wait_until with ``check=pipe.check_alive``, so they fail at once if a part dies."""

from __future__ import annotations

from helpers import wait_until

from arena.pipeline import Pipeline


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
    """The session's trials once its plan is complete and none is running; None before."""
    trials = pipe.api.get(f"/api/sessions/{session_id}/trials")
    if pipe.api.get(f"/api/sessions/{session_id}")["next_slot"] is None and all(t["outcome"] for t in trials):
        return trials
    return None
