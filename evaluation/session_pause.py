"""A session's pause: after an emergency stop, or when its robot's battery runs low, no trial of the session
starts until an operator resumes it.

The pause is stored with the session (``sessions.paused_reason``, ``paused_at``, ``paused_by``; events
``session_paused`` / ``session_resumed``), so it survives a restart of the service, and the store refuses to
open a trial of a paused session (HTTP 409 with the sentence of :func:`evaluation.store.paused_refusal`): the
API's start, the runner's unattended chain and any other writer all meet the same check. An emergency stop
also remembers when it stopped each robot, so a start that was being prepared at that moment (reset, store)
does not send its goal afterwards (:meth:`SessionPauses.stopped_during`).
"""

from __future__ import annotations

import time
from collections.abc import Iterable

from evaluation.runner_protocol import RunnerError
from evaluation.schemas import SessionOut
from evaluation.store import Store, paused_refusal

EMERGENCY_STOP = "emergency_stop"
BATTERY_LOW = "battery_low"


class SessionPauses:
    def __init__(self, store: Store) -> None:
        self.store = store
        self._stopped: dict[str, float] = {}  # namespace -> time.monotonic() of its last emergency stop

    def pause(self, namespaces: Iterable[str] | None, reason: str, actor: str, detail: dict | None = None) -> list[int]:
        """Pause the unfinished sessions of these robots (None: of every robot); returns their ids."""
        return self.store.pause_sessions(None if namespaces is None else list(namespaces), reason, actor, detail)

    @staticmethod
    def check(session: SessionOut) -> None:
        """Refuse (409) a trial of a paused session."""
        if session.paused is not None:
            raise RunnerError(paused_refusal(session.id, session.paused.reason, session.paused.by))

    def stopped(self, namespaces: Iterable[str]) -> None:
        """These robots were emergency-stopped now (called under the runner's lock)."""
        now = time.monotonic()
        for ns in namespaces:
            self._stopped[ns] = now

    def stopped_during(self, ns: str, since: float) -> bool:
        """Whether robot ``ns`` was emergency-stopped after ``since`` (a time.monotonic())."""
        return self._stopped.get(ns, -float("inf")) >= since

    def resume(self, session: SessionOut, actor: str, note: str) -> SessionOut:
        return self.store.resume_session(session.id, actor, note)
