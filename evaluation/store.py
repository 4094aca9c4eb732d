"""The store: every read and write of evaluation data goes through :class:`Store`.

The HTTP API and the trial runner share one Store (it is thread-safe: each call is its own transaction).
A change and its audit event commit together, so the event log never disagrees with the data. Errors are
typed for the API (``evaluation.errors``): NotFound (404), Conflict (409: the data's state forbids it),
Invalid (422: bad arguments).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Iterator, Mapping
from contextlib import contextmanager
from datetime import UTC, datetime
from typing import Any

import sqlalchemy as sa
from sqlalchemy.engine import Engine
from sqlalchemy.orm import Session, joinedload, selectinload, sessionmaker

from evaluation.db import WRITE, create_engine, migrate
from evaluation.errors import Conflict, Invalid, NotFound, check_finite
from evaluation.models import EvalSession, Event, Outcome, TrajectorySample, Trial, TrialMessage
from evaluation.schemas import (
    COUNTED,
    EventOut,
    Message,
    Plan,
    Pose,
    Sample,
    SampleOut,
    SessionCreate,
    SessionOut,
    Slot,
    TrialOut,
)
from evaluation.store_records import (
    MESSAGE_TOPIC,
    known_msgtype,
    plan_json,
    plan_of,
    session_out,
    trajectory_length,
    trial_out,
)

INTERRUPTED_REASON = "the service stopped while the trial was running"


def now() -> datetime:
    return datetime.now(UTC)


def paused_refusal(session_id: int, reason: str, by: str | None) -> str:
    """The 409 sentence for a trial asked of a paused session."""
    why = {"emergency_stop": "after an emergency stop", "battery_low": "because the robot's battery is low"}
    return (f"session {session_id} is paused {why.get(reason, f'({reason})')}"
            f"{f' (by {by})' if by else ''}: no trial starts until an operator resumes it "
            f"(POST /api/sessions/{session_id}/resume, or Resume on the dashboard)")


class Store:
    def __init__(self, engine: Engine) -> None:
        self.engine = engine
        self._reader = sessionmaker(engine, expire_on_commit=False)
        self._writer = sessionmaker(engine.execution_options(**{WRITE: True}), expire_on_commit=False)

    @classmethod
    def open(cls, url: str) -> Store:
        """Connect to ``url`` and migrate its schema to the newest revision."""
        engine = create_engine(url)
        migrate(engine)
        return cls(engine)

    def close(self) -> None:
        self.engine.dispose()

    @contextmanager
    def _write(self) -> Iterator[Session]:
        with self._writer.begin() as db:
            yield db

    @contextmanager
    def _read(self) -> Iterator[Session]:
        with self._reader() as db:
            yield db

    # --- events ---------------------------------------------------------------------------------------

    @staticmethod
    def _log(db: Session, kind: str, actor: str, session_id: int | None = None, trial_id: int | None = None,
             **detail: Any) -> Event:
        event = Event(at=now(), actor=actor or "anonymous", kind=kind, session_id=session_id, trial_id=trial_id,
                      detail=detail)
        db.add(event)
        return event

    def add_event(self, kind: str, actor: str, *, session_id: int | None = None, trial_id: int | None = None,
                  detail: dict[str, Any] | None = None) -> EventOut:
        """Record who did what (``kind``: e.g. robot_at_start, goal_published, abort_requested)."""
        if not 1 <= len(kind) <= 40:
            raise Invalid(f"event kind must be 1-40 characters, got {kind!r}")
        with self._write() as db:
            if trial_id is not None:
                session_id = self._trial(db, trial_id).session_id
            elif session_id is not None:
                self._session(db, session_id)
            event = self._log(db, kind, actor, session_id, trial_id, **(detail or {}))
            db.flush()
            return EventOut.model_validate(event)

    def events(self, *, session_id: int | None = None, trial_id: int | None = None, limit: int | None = None,
               offset: int = 0) -> list[EventOut]:
        query = sa.select(Event).order_by(Event.id).limit(limit).offset(offset)
        if session_id is not None:
            query = query.where(Event.session_id == session_id)
        if trial_id is not None:
            query = query.where(Event.trial_id == trial_id)
        with self._read() as db:
            return [EventOut.model_validate(e) for e in db.scalars(query)]

    # --- sessions -------------------------------------------------------------------------------------

    @staticmethod
    def _session(db: Session, session_id: int) -> EvalSession:
        row = db.get(EvalSession, session_id, options=[selectinload(EvalSession.trials)])
        if row is None:
            raise NotFound(f"session {session_id} not found")
        return row

    def create_session(self, spec: SessionCreate, plan: Plan, actor: str = "") -> SessionOut:
        """Store a new session with its plan (goals already resolved against the world)."""
        fields = spec.model_dump(exclude={"goals", "trials_per_goal", "models", "order", "order_seed", "algorithm",
                                          "model_id", "model_hash"})
        columns = spec.session_columns()
        row = EvalSession(**fields, **columns, created_at=now(), plan=plan_json(plan))
        with self._write() as db:
            db.add(row)
            db.flush()
            self._log(db, "session_created", actor or spec.operator, row.id, name=spec.name, world=spec.world,
                      algorithm=columns["algorithm"], plan=row.plan)
            return session_out(row, [])

    def get_session(self, session_id: int) -> SessionOut:
        with self._read() as db:
            row = self._session(db, session_id)
            return session_out(row, row.trials)

    def list_sessions(self, *, world: str | None = None, algorithm: str | None = None, limit: int | None = None,
                      offset: int = 0) -> list[SessionOut]:
        query = sa.select(EvalSession).options(selectinload(EvalSession.trials)).order_by(EvalSession.id)
        if world is not None:
            query = query.where(EvalSession.world == world)
        if algorithm is not None:
            query = query.where(EvalSession.algorithm == algorithm)
        with self._read() as db:
            return [session_out(row, row.trials) for row in db.scalars(query.limit(limit).offset(offset))]

    def pause_sessions(self, namespaces: Iterable[str] | None, reason: str, actor: str,
                       detail: dict[str, Any] | None = None) -> list[int]:
        """Pause the sessions of robots ``namespaces`` (None: of every robot) whose plan is not complete and which
        are not paused already; returns their ids. A paused session starts no trial until :meth:`resume_session`."""
        query = sa.select(EvalSession).options(selectinload(EvalSession.trials)).where(
            EvalSession.paused_reason.is_(None)).order_by(EvalSession.id)
        if namespaces is not None:
            query = query.where(EvalSession.robot_namespace.in_(list(namespaces)))
        with self._write() as db:
            rows = [r for r in db.scalars(query.with_for_update()) if session_out(r, r.trials).next_slot is not None]
            for row in rows:
                row.paused_reason, row.paused_at, row.paused_by = reason, now(), actor or "anonymous"
                self._log(db, "session_paused", actor, row.id, **{**(detail or {}), "cause": reason})
            return [row.id for row in rows]

    def resume_session(self, session_id: int, actor: str, note: str = "") -> SessionOut:
        """An operator lets a paused session start trials again (Conflict if it is not paused)."""
        with self._write() as db:
            row = self._session(db, session_id)
            if row.paused_reason is None:
                raise Conflict(f"session {session_id} is not paused")
            self._log(db, "session_resumed", actor, session_id, cause=row.paused_reason,
                      paused_by=row.paused_by, note=note)
            row.paused_reason = row.paused_at = row.paused_by = None
            return session_out(row, row.trials)

    def session_namespaces(self) -> set[str]:
        """The robot namespaces sessions name: the robots the runner follows (besides configured ones)."""
        with self._read() as db:
            return set(db.scalars(sa.select(EvalSession.robot_namespace).distinct()))

    # --- trials ---------------------------------------------------------------------------------------

    @staticmethod
    def _trial(db: Session, trial_id: int, lock: bool = False) -> Trial:
        row = db.get(Trial, trial_id, options=[joinedload(Trial.session, innerjoin=True)], with_for_update=lock)
        if row is None:
            raise NotFound(f"trial {trial_id} not found")
        return row

    def create_trial(self, session_id: int, slot: Slot, start: Pose, *, started_at: datetime | None = None,
                     shortest_path: float | None = None, model_hash: str | None = None,
                     battery_start: float | None = None, actor: str = "runner") -> TrialOut:
        """Open a trial of a planned slot; the robot must not be running another trial, its session not be
        paused. The trial records the slot's model (the plan's, else the session's); ``model_hash``: the hash
        the agent reported for it, stored where the session gave none."""
        with self._write() as db:
            session = self._session(db, session_id)
            plan = plan_of(session)
            if session.paused_reason is not None:
                raise Conflict(paused_refusal(session_id, session.paused_reason, session.paused_by))
            if slot.goal_index >= len(plan.goals) or slot.repetition >= plan.trials_per_goal:
                raise Invalid(f"slot goal {slot.goal_index} repetition {slot.repetition} is not in the plan of "
                              f"session {session_id} ({len(plan.goals)} goals x {plan.trials_per_goal} trials)")
            busy = db.scalars(sa.select(Trial).join(EvalSession).where(
                Trial.outcome.is_(None), EvalSession.robot_namespace == session.robot_namespace)).first()
            if busy is not None:
                raise Conflict(f"trial {busy.id} (session {busy.session_id}) is still running on robot "
                               f"'{session.robot_namespace or '/'}'; finish or abort it first")
            if any(t.goal_index == slot.goal_index and t.repetition == slot.repetition and t.outcome in COUNTED
                   for t in session.trials):
                raise Conflict(f"goal {slot.goal_index} repetition {slot.repetition} of session {session_id} "
                               "already has a result; override that trial's outcome to 'aborted' to run it again")
            if shortest_path is not None and not (math.isfinite(shortest_path) and shortest_path > 0):
                raise Invalid(f"shortest_path must be a positive number of metres, got {shortest_path}")
            if battery_start is not None:
                check_finite("trial battery_start", battery_start)
            goal = plan.goals[slot.goal_index]
            model = plan.model_for(slot) or session
            row = Trial(session_id=session_id, goal_index=slot.goal_index, goal_x=goal.x, goal_y=goal.y,
                        repetition=slot.repetition, start_x=start.x, start_y=start.y, start_yaw=start.yaw,
                        started_at=started_at or now(), shortest_path=shortest_path, algorithm=model.algorithm,
                        model_id=model.model_id, model_hash=model.model_hash or model_hash or "",
                        battery_start=battery_start, session=session)
            db.add(row)
            db.flush()
            self._log(db, "trial_started", actor, session_id, row.id, goal_index=slot.goal_index,
                      repetition=slot.repetition, goal=[goal.x, goal.y], start=[start.x, start.y, start.yaw],
                      model_id=row.model_id, model_hash=row.model_hash, algorithm=row.algorithm)
            return trial_out(row)

    def _running(self, db: Session, trial_id: int, lock: bool = False) -> Trial:
        row = self._trial(db, trial_id, lock)
        if row.outcome is not None:
            raise Conflict(f"trial {trial_id} is finished ({row.outcome.value})")
        return row

    @staticmethod
    def _all_running(db: Session, trial_ids: set[int]) -> None:
        """:meth:`_running` for several trials in one query (the writer's flush, ten times a second)."""
        if not trial_ids:
            return
        outcomes = dict(db.execute(sa.select(Trial.id, Trial.outcome).where(Trial.id.in_(trial_ids))).all())
        for trial_id in sorted(trial_ids):
            if trial_id not in outcomes:
                raise NotFound(f"trial {trial_id} not found")
            if outcomes[trial_id] is not None:
                raise Conflict(f"trial {trial_id} is finished ({Outcome(outcomes[trial_id]).value})")

    def append_samples(self, trial_id: int, samples: Iterable[Sample]) -> int:
        """Add a batch of poses to a running trial; returns how many were stored."""
        return self.append_batch({trial_id: samples}, {})[0]

    def append_messages(self, trial_id: int, messages: Iterable[Message]) -> int:
        """Add a batch of raw ROS 2 messages (scan, cmd_vel, goal_pose...) to a running trial's log."""
        return self.append_batch({}, {trial_id: messages})[1]

    def append_batch(self, samples: Mapping[int, Iterable[Sample]],
                     messages: Mapping[int, Iterable[Message]]) -> tuple[int, int]:
        """Poses and messages of several running trials in one transaction (the runner's periodic flush: one
        commit for every robot); returns how many of each were stored. Stores nothing if a trial is not
        running."""
        sample_rows = [{**r, "trial_id": trial_id} for trial_id, batch in samples.items()
                       for r in self._sample_rows(trial_id, batch)]
        message_rows = [{**r, "trial_id": trial_id} for trial_id, batch in messages.items()
                        for r in self._message_rows(trial_id, batch)]
        with self._write() as db:
            self._all_running(db, {*samples, *messages})
            conn = db.connection()  # Core executemany: the ORM's bulk path costs more than the insert itself
            if sample_rows:
                conn.execute(sa.insert(TrajectorySample.__table__), sample_rows)
            if message_rows:
                conn.execute(sa.insert(TrialMessage.__table__), message_rows)
        return len(sample_rows), len(message_rows)

    @staticmethod
    def _sample_rows(trial_id: int, samples: Iterable[Sample]) -> list[dict[str, Any]]:
        rows = [Sample(*s)._asdict() for s in samples]
        for r in rows:
            check_finite(f"trial {trial_id} sample", r["t"], r["x"], r["y"], r["yaw"])
            if not 1 <= len(r["source"]) <= 32:
                raise Invalid(f"sample source must be 1-32 characters, got {r['source']!r}")
        return rows

    @staticmethod
    def _message_rows(trial_id: int, messages: Iterable[Message]) -> list[dict[str, Any]]:
        rows = [Message(*m)._asdict() for m in messages]
        for r in rows:
            check_finite(f"trial {trial_id} message", r["t"])
            if not MESSAGE_TOPIC.match(r["topic"]):
                raise Invalid(f"message topic {r['topic']!r}: expected a ROS name without namespace, e.g. scan")
            if not known_msgtype(r["msgtype"]):
                raise Invalid(f"message type {r['msgtype']!r} is not a ROS 2 Humble type")
            r["data"] = bytes(r["data"])
        return rows

    def finish_trial(self, trial_id: int, outcome: Outcome | str, *, ended_at: datetime | None = None,
                     episode_time: float | None = None, path_length: float | None = None,
                     min_clearance: float | None = None, n_commands: int | None = None,
                     battery_end: float | None = None, actor: str = "runner", paused_time: float | None = None,
                     **detail: Any) -> TrialOut:
        """Close a running trial with the runner's decision. Missing ``episode_time`` is end minus start;
        missing ``path_length`` is the length of the stored trajectory (of its first sample's source)."""
        try:
            outcome = Outcome(outcome)
        except ValueError:
            raise Invalid(f"unknown outcome {outcome!r}; expected one of {', '.join(Outcome)}") from None
        with self._write() as db:
            row = self._running(db, trial_id, lock=True)
            row.ended_at = ended_at or now()
            row.episode_time = episode_time if episode_time is not None else (row.ended_at - row.started_at).total_seconds()
            row.path_length = path_length if path_length is not None else trajectory_length(db, trial_id)
            row.min_clearance, row.n_commands, row.battery_end = min_clearance, n_commands, battery_end
            row.paused_time = paused_time
            check_finite(f"trial {trial_id} metrics", *(v for v in (row.episode_time, row.path_length, min_clearance,
                                                                    battery_end, paused_time) if v is not None))
            row.outcome = row.auto_outcome = outcome
            self._log(db, "trial_finished", actor, row.session_id, trial_id, outcome=outcome.value,
                      episode_time=row.episode_time, path_length=row.path_length, min_clearance=min_clearance,
                      n_commands=n_commands, **({"paused_time": paused_time} if paused_time else {}), **detail)
            return trial_out(row)

    def override_outcome(self, trial_id: int, outcome: Outcome | str, reason: str, actor: str) -> TrialOut:
        """An operator corrects a finished trial's outcome; the automatic one stays in ``auto_outcome``."""
        if outcome not in ("success", "collision", "timeout", "aborted"):
            raise Invalid(f"an outcome can be overridden to success, collision, timeout or aborted, not {outcome!r}")
        if not reason.strip():
            raise Invalid("an override needs a reason")
        with self._write() as db:
            row = self._trial(db, trial_id, lock=True)
            if row.outcome is None:
                raise Conflict(f"trial {trial_id} is still running; abort it, then override its outcome")
            previous, row.outcome, row.override_reason = row.outcome, Outcome(outcome), reason
            self._log(db, "outcome_overridden", actor, row.session_id, trial_id, previous=previous.value,
                      outcome=row.outcome.value, auto_outcome=row.auto_outcome.value, reason=reason)
            return trial_out(row)

    def interrupt_running_trials(self, actor: str = "service") -> list[int]:
        """Mark trials left running by a crash as interrupted (called at startup); returns their ids."""
        with self._write() as db:
            rows = db.scalars(sa.select(Trial).where(Trial.outcome.is_(None)).with_for_update()).all()
            for row in rows:
                last = db.scalar(sa.select(sa.func.max(TrajectorySample.t)).where(TrajectorySample.trial_id == row.id))
                ended = datetime.fromtimestamp(last, UTC) if last is not None else row.started_at
                row.ended_at = max(ended, row.started_at)
                row.outcome = row.auto_outcome = Outcome.interrupted
                self._log(db, "trial_interrupted", actor, row.session_id, row.id, reason=INTERRUPTED_REASON,
                          last_sample_t=last)
            return [row.id for row in rows]

    def get_trial(self, trial_id: int) -> TrialOut:
        with self._read() as db:
            return trial_out(self._trial(db, trial_id))

    def running_trial_ids(self) -> list[int]:
        """The ids of the running trials, in order (the health check's: no trial is loaded for it)."""
        with self._read() as db:
            return list(db.scalars(sa.select(Trial.id).where(Trial.outcome.is_(None)).order_by(Trial.id)))

    def list_trials(self, *, session_id: int | None = None, world: str | None = None, algorithm: str | None = None,
                    outcome: Outcome | None = None, state: str | None = None, limit: int | None = None,
                    offset: int = 0) -> list[TrialOut]:
        query = sa.select(Trial).join(EvalSession).options(joinedload(Trial.session)).order_by(Trial.id)
        for column, value in ((Trial.session_id, session_id), (EvalSession.world, world),
                              (Trial.algorithm, algorithm), (Trial.outcome, outcome)):
            if value is not None:
                query = query.where(column == value)
        if state is not None:
            query = query.where(Trial.outcome.is_(None) if state == "running" else Trial.outcome.is_not(None))
        with self._read() as db:
            return [trial_out(row) for row in db.scalars(query.limit(limit).offset(offset))]

    def trajectory(self, trial_id: int, source: str | None = None) -> list[SampleOut]:
        query = (sa.select(TrajectorySample).where(TrajectorySample.trial_id == trial_id)
                 .order_by(TrajectorySample.t, TrajectorySample.id))
        if source is not None:
            query = query.where(TrajectorySample.source == source)
        with self._read() as db:
            self._trial(db, trial_id)
            return [SampleOut.model_validate(s) for s in db.scalars(query)]

    def message_times(self, trial_id: int, topic: str) -> tuple[list[float], int]:
        """The stamps of a trial's messages on ``topic``, in order, and their stored size in bytes."""
        where = (TrialMessage.trial_id == trial_id, TrialMessage.topic == topic)
        with self._read() as db:
            self._trial(db, trial_id)
            times = db.scalars(sa.select(TrialMessage.t).where(*where).order_by(TrialMessage.t, TrialMessage.id)).all()
            size = db.scalar(sa.select(sa.func.coalesce(sa.func.sum(sa.func.length(TrialMessage.data)), 0)).where(*where))
            return list(times), int(size)

    def message_near(self, trial_id: int, topic: str, t: float) -> Message | None:
        """The trial's message on ``topic`` stamped nearest ``t`` (the earlier of two as near); None if none."""
        base = sa.select(TrialMessage).where(TrialMessage.trial_id == trial_id, TrialMessage.topic == topic)
        with self._read() as db:
            self._trial(db, trial_id)
            before = db.scalars(base.where(TrialMessage.t <= t).order_by(TrialMessage.t.desc()).limit(1)).first()
            after = db.scalars(base.where(TrialMessage.t > t).order_by(TrialMessage.t).limit(1)).first()
            near = [m for m in (before, after) if m is not None]
            if not near:
                return None
            m = min(near, key=lambda m: abs(m.t - t))
            return Message(m.t, m.topic, m.msgtype, m.data)

    def messages(self, trial_id: int) -> list[Message]:
        query = sa.select(TrialMessage).where(TrialMessage.trial_id == trial_id).order_by(TrialMessage.t, TrialMessage.id)
        with self._read() as db:
            self._trial(db, trial_id)
            return [Message(m.t, m.topic, m.msgtype, m.data) for m in db.scalars(query)]
