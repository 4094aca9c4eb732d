"""What the HTTP API needs from a trial runner (``evaluation/runner.py`` implements it).

The API validates requests and logs who asked for what; the runner does the physical work and writes
trials through the same :class:`evaluation.store.Store` (create_trial, append_samples, append_messages,
finish_trial, add_event). Methods are called from the API's worker threads and must return quickly:
the runner drives a trial in its own threads. A runner refusal (robot busy, not at the start, tracker
lost) is a :class:`RunnerError` and reaches the client as HTTP 409 with its message.

A runner that follows robots also exposes ``hub``, an :class:`evaluation.live_hub.LiveHub` it feeds, which
``/api/live/*`` (:mod:`evaluation.api.live`) serve; without one those answer 503. Such a runner follows only
the robots it is told of, and exposes ``track(namespace)``: call it when a session names a robot, so the robot
is followed at once (the runner also reads the sessions' namespaces from the store about once a second).
``evaluation.runner.create_runner(store, zenoh_options, settings)`` builds the runner for ``arena serve``.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

from evaluation.schemas import SessionOut, Slot, StopOut, TrialOut


class RunnerError(RuntimeError):
    """The runner cannot do this now; the message says why (HTTP 409)."""


@runtime_checkable
class TrialRunner(Protocol):
    def start_trial(self, session: SessionOut, slot: Slot, operator: str) -> TrialOut:
        """Begin the planned trial ``slot`` of ``session``; returns it once created in the store."""

    def abort_trial(self, trial: TrialOut, operator: str, reason: str) -> None:
        """Stop a running trial (zero velocity); the runner finishes it with outcome ``aborted``."""

    def confirm_at_start(self, session: SessionOut, operator: str) -> None:
        """The operator says the robot is back at the start pose (the runner may check the tracker)."""

    def emergency_stop(self, namespace: str | None, operator: str, reason: str) -> StopOut:
        """Stop the robot (None: every robot) now even if its agent hangs, abort its running trial (reason
        ``emergency_stop``) and pause its sessions; returns what it did."""

    def resume_session(self, session: SessionOut, operator: str, note: str) -> SessionOut:
        """Lift a session's pause (the runner may refuse, e.g. while the battery is still low)."""

    def close(self) -> None:
        """Stop driving (zero velocity), finish or interrupt what runs, close the Zenoh session."""
