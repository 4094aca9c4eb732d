"""Row -> record conversions, trajectory length, and checks the store applies to what the runner hands it."""

from __future__ import annotations

import re
from collections.abc import Sequence

import numpy as np
import sqlalchemy as sa
from sqlalchemy.orm import Session

from evaluation.models import EvalSession, TrajectorySample, Trial
from evaluation.schemas import COUNTED, Paused, Plan, Point, Pose, SessionOut, Slot, TrialOut
from wire.codecs import typestore

MESSAGE_TOPIC = re.compile(r"^[A-Za-z][A-Za-z0-9_]*(/[A-Za-z][A-Za-z0-9_]*)*$")


def known_msgtype(name: str) -> bool:
    return name in typestore().types


def path_length(xy: np.ndarray) -> float:
    """Length of a polyline (N, 2) in metres."""
    return float(np.hypot(*np.diff(xy, axis=0).T).sum()) if len(xy) > 1 else 0.0


def trajectory_length(db: Session, trial_id: int) -> float | None:
    """Length of a trial's stored path, over the samples of its first sample's source (None: no samples).
    One source only: interleaving tracker and odometry poses would add their disagreement as distance."""
    first = db.scalars(sa.select(TrajectorySample.source).where(TrajectorySample.trial_id == trial_id)
                       .order_by(TrajectorySample.t).limit(1)).first()
    if first is None:
        return None
    xy = db.execute(sa.select(TrajectorySample.x, TrajectorySample.y).where(
        TrajectorySample.trial_id == trial_id, TrajectorySample.source == first).order_by(TrajectorySample.t)).all()
    return path_length(np.array(xy, dtype=float).reshape(-1, 2))


MODEL_KEYS = ("models", "order", "order_seed", "assignment")  # a plan's keys beyond goals and trials_per_goal


def plan_json(plan: Plan) -> dict:
    """The plan as stored: goals as [x, y] pairs; the model keys only in a session of several models, so a
    session of one model stores exactly what it always did."""
    stored = {"goals": [[g.x, g.y] for g in plan.goals], "trials_per_goal": plan.trials_per_goal}
    if plan.models:
        stored |= plan.model_dump(mode="json", include=set(MODEL_KEYS))
    return stored


def plan_of(row: EvalSession) -> Plan:
    extra = {k: row.plan[k] for k in MODEL_KEYS if k in row.plan}
    return Plan(goals=[Point(x=x, y=y) for x, y in row.plan["goals"]], trials_per_goal=row.plan["trials_per_goal"],
                **extra)


def session_out(row: EvalSession, trials: Sequence[Trial]) -> SessionOut:
    """A session with its progress: slots done (valid outcome) and the next slot neither done nor running."""
    plan = plan_of(row)
    done = {(t.goal_index, t.repetition) for t in trials if t.outcome in COUNTED}
    running = {(t.goal_index, t.repetition) for t in trials if t.outcome is None}
    slots = plan.slots()
    pending = [s for s in slots if (s.goal_index, s.repetition) not in done | running]
    return SessionOut(id=row.id, name=row.name, world=row.world, algorithm=row.algorithm, model_id=row.model_id,
                      model_hash=row.model_hash, robot_namespace=row.robot_namespace, operator=row.operator,
                      notes=row.notes, plan=plan, created_at=row.created_at,
                      trials_done=sum((s.goal_index, s.repetition) in done for s in slots), trials_planned=len(slots),
                      next_slot=Slot.model_validate(pending[0]) if pending else None,
                      paused=(None if row.paused_reason is None else
                              Paused(reason=row.paused_reason, at=row.paused_at, by=row.paused_by or "")))


def trial_out(row: Trial) -> TrialOut:
    return TrialOut(id=row.id, session_id=row.session_id, world=row.session.world, algorithm=row.algorithm,
                    model_id=row.model_id, model_hash=row.model_hash,
                    goal_index=row.goal_index, goal=Point(x=row.goal_x, y=row.goal_y), repetition=row.repetition,
                    start=Pose(x=row.start_x, y=row.start_y, yaw=row.start_yaw), started_at=row.started_at,
                    ended_at=row.ended_at, outcome=row.outcome, auto_outcome=row.auto_outcome,
                    override_reason=row.override_reason, episode_time=row.episode_time,
                    paused_time=row.paused_time, path_length=row.path_length,
                    min_clearance=row.min_clearance, n_commands=row.n_commands, shortest_path=row.shortest_path,
                    battery_start=row.battery_start, battery_end=row.battery_end)
