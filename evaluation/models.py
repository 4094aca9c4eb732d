"""The database schema as SQLAlchemy 2 typed ORM classes.

A session is one evaluation campaign in one world, of one model or of several in a counterbalanced order;
its plan (goals x trials per goal, and the models' assignment) is stored with it. A trial is one run from
the start pose to one goal, and records the model that drove it (in a session of one model, the
session's). While a trial runs its ``outcome`` is NULL; ``auto_outcome`` keeps the runner's own decision
when an operator overrides ``outcome``. Trajectory samples are the robot's poses; trial messages are raw
ROS 2 CDR payloads (scan, cmd_vel, goal_pose, ...) the runner recorded, kept byte for byte so an export
replays exactly what was on the wire. Events are the audit log: who did what, when. A paused session
(``paused_reason`` set: an emergency stop, a low battery) starts no trial until an operator resumes it.
"""

from __future__ import annotations

from datetime import UTC, datetime
from typing import Any

import sqlalchemy as sa
from sqlalchemy.orm import DeclarativeBase, Mapped, mapped_column, relationship

from domain.task import Outcome

NAMING = {
    "ix": "ix_%(column_0_label)s",
    "uq": "uq_%(table_name)s_%(column_0_name)s",
    "ck": "ck_%(table_name)s_%(constraint_name)s",
    "fk": "fk_%(table_name)s_%(column_0_name)s_%(referred_table_name)s",
    "pk": "pk_%(table_name)s",
}


class UTCDateTime(sa.TypeDecorator):
    """Timezone-aware UTC datetimes on every backend (SQLite drops the zone; this puts it back)."""

    impl = sa.DateTime(timezone=True)
    cache_ok = True

    def process_bind_param(self, value: datetime | None, dialect) -> datetime | None:
        if value is None:
            return None
        if value.tzinfo is None:
            raise ValueError(f"naive datetime {value!r}: give a timezone-aware one")
        return value.astimezone(UTC)

    def process_result_value(self, value: datetime | None, dialect) -> datetime | None:
        if value is None:
            return None
        return value.replace(tzinfo=UTC) if value.tzinfo is None else value.astimezone(UTC)


BigId = sa.BigInteger().with_variant(sa.Integer(), "sqlite")  # SQLite autoincrements INTEGER keys only


def outcome_type(name: str) -> sa.Enum:
    """Outcomes (:class:`domain.task.Outcome`, stored by member name, which is its value) as VARCHAR + CHECK
    (portable, and a new outcome needs no PostgreSQL enum migration)."""
    return sa.Enum(Outcome, native_enum=False, create_constraint=True, length=16, name=name, validate_strings=True)



class Base(DeclarativeBase):
    metadata = sa.MetaData(naming_convention=NAMING)
    type_annotation_map = {datetime: UTCDateTime(), dict[str, Any]: sa.JSON(), float: sa.Double()}


class EvalSession(Base):
    __tablename__ = "sessions"

    id: Mapped[int] = mapped_column(primary_key=True)
    name: Mapped[str] = mapped_column(sa.String(200))
    world: Mapped[str] = mapped_column(sa.String(64), index=True)
    algorithm: Mapped[str] = mapped_column(sa.String(32), index=True)
    model_id: Mapped[str] = mapped_column(sa.String(200))
    model_hash: Mapped[str] = mapped_column(sa.String(128))
    robot_namespace: Mapped[str] = mapped_column(sa.String(64))
    operator: Mapped[str] = mapped_column(sa.String(100))
    notes: Mapped[str] = mapped_column(sa.Text)
    plan: Mapped[dict[str, Any]]  # {"goals": [[x, y], ...], "trials_per_goal": n[, "models", "order", ...]}
    created_at: Mapped[datetime]
    paused_reason: Mapped[str | None] = mapped_column(sa.String(40))  # emergency_stop | battery_low; NULL: not paused
    paused_at: Mapped[datetime | None]
    paused_by: Mapped[str | None] = mapped_column(sa.String(100))

    trials: Mapped[list[Trial]] = relationship(back_populates="session", order_by="Trial.id")


class Trial(Base):
    __tablename__ = "trials"

    id: Mapped[int] = mapped_column(primary_key=True)
    session_id: Mapped[int] = mapped_column(sa.ForeignKey("sessions.id", ondelete="CASCADE"), index=True)
    goal_index: Mapped[int]
    goal_x: Mapped[float]
    goal_y: Mapped[float]
    repetition: Mapped[int]
    start_x: Mapped[float]
    start_y: Mapped[float]
    start_yaw: Mapped[float]
    started_at: Mapped[datetime]
    ended_at: Mapped[datetime | None]
    outcome: Mapped[Outcome | None] = mapped_column(outcome_type("outcome"), index=True)
    auto_outcome: Mapped[Outcome | None] = mapped_column(outcome_type("auto_outcome"))
    override_reason: Mapped[str | None] = mapped_column(sa.Text)
    episode_time: Mapped[float | None]  # seconds, pauses left out
    paused_time: Mapped[float | None]  # seconds the trial was paused (no pose of the robot); NULL: before 0004
    path_length: Mapped[float | None]  # metres
    min_clearance: Mapped[float | None]  # metres, robot centre to nearest obstacle
    n_commands: Mapped[int | None]  # cmd_vel messages the policy sent
    shortest_path: Mapped[float | None]  # metres; NULL: straight line start-goal (for SPL)
    # The model that drove it: the session's, or in a session of several the one its plan assigned.
    algorithm: Mapped[str] = mapped_column(sa.String(32), index=True, server_default="")
    model_id: Mapped[str] = mapped_column(sa.String(200), server_default="")
    model_hash: Mapped[str] = mapped_column(sa.String(128), server_default="")
    battery_start: Mapped[float | None]  # volts when the trial started; NULL: no battery_state heard
    battery_end: Mapped[float | None]  # volts when it ended

    session: Mapped[EvalSession] = relationship(back_populates="trials")


class TrajectorySample(Base):
    __tablename__ = "trajectory_samples"
    __table_args__ = (sa.Index("ix_trajectory_samples_trial_t", "trial_id", "t"),)

    id: Mapped[int] = mapped_column(BigId, primary_key=True)
    trial_id: Mapped[int] = mapped_column(sa.ForeignKey("trials.id", ondelete="CASCADE"))
    t: Mapped[float]  # seconds since the UNIX epoch (the pose's stamp)
    x: Mapped[float]
    y: Mapped[float]
    yaw: Mapped[float]
    source: Mapped[str] = mapped_column(sa.String(32))  # tracker | odom | sim ...


class TrialMessage(Base):
    __tablename__ = "trial_messages"
    __table_args__ = (sa.Index("ix_trial_messages_trial_t", "trial_id", "t"),)

    id: Mapped[int] = mapped_column(BigId, primary_key=True)
    trial_id: Mapped[int] = mapped_column(sa.ForeignKey("trials.id", ondelete="CASCADE"))
    t: Mapped[float]  # seconds since the UNIX epoch (receive time)
    topic: Mapped[str] = mapped_column(sa.String(64))  # ROS topic without namespace: scan, cmd_vel, goal_pose
    msgtype: Mapped[str] = mapped_column(sa.String(100))  # e.g. sensor_msgs/msg/LaserScan
    data: Mapped[bytes] = mapped_column(sa.LargeBinary)  # CDR with its encapsulation header


class Event(Base):
    __tablename__ = "events"

    id: Mapped[int] = mapped_column(primary_key=True)
    at: Mapped[datetime] = mapped_column(index=True)
    actor: Mapped[str] = mapped_column(sa.String(100))
    kind: Mapped[str] = mapped_column(sa.String(40))
    session_id: Mapped[int | None] = mapped_column(sa.ForeignKey("sessions.id", ondelete="CASCADE"), index=True)
    trial_id: Mapped[int | None] = mapped_column(sa.ForeignKey("trials.id", ondelete="CASCADE"), index=True)
    detail: Mapped[dict[str, Any]]
