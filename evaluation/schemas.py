"""Records the store returns and the HTTP API speaks (pydantic), plus the runner's input tuples.

The same models serve the store, the API's OpenAPI schema and the exports, so a field has one name
everywhere. Text fields refuse NUL characters and unpaired surrogates, which SQLite or PostgreSQL would
otherwise reject with a server error.
"""

from __future__ import annotations

from datetime import datetime
from typing import Annotated, Any, Literal, NamedTuple

from pydantic import AfterValidator, BaseModel, ConfigDict, Field, FiniteFloat, StringConstraints, computed_field

from evaluation.models import Outcome
from wire.keys import check_namespace

COUNTED = (Outcome.success, Outcome.collision, Outcome.timeout)  # outcomes of a valid trial
OVERRIDABLE = Literal["success", "collision", "timeout", "aborted"]
MAX_ID = 2**31 - 1  # INTEGER keys on every backend


def _storable(text: str) -> str:
    if "\x00" in text:
        raise ValueError("must not contain NUL characters")
    try:
        text.encode("utf-8")
    except UnicodeEncodeError:
        raise ValueError("must be valid Unicode text (found an unpaired surrogate)") from None
    return text


def Text(max_length: int, min_length: int = 0):  # noqa: N802 - reads as a type in annotations
    return Annotated[str, StringConstraints(min_length=min_length, max_length=max_length), AfterValidator(_storable)]


Algorithm = Annotated[str, StringConstraints(pattern=r"^[A-Za-z0-9][A-Za-z0-9_.+-]*$", min_length=1, max_length=32),
                     AfterValidator(str.lower)]
WorldName = Annotated[str, StringConstraints(pattern=r"^[A-Za-z0-9][A-Za-z0-9_.-]*$", min_length=1, max_length=64)]
Namespace = Annotated[str, StringConstraints(max_length=64), AfterValidator(check_namespace)]
Hash = Annotated[str, StringConstraints(pattern=r"^([A-Za-z0-9][A-Za-z0-9:+/=_.-]*)?$", max_length=128)]  # no formula
Id = Annotated[int, Field(ge=1, le=MAX_ID)]


class _Record(BaseModel):
    model_config = ConfigDict(from_attributes=True, extra="forbid")


class Point(_Record):
    x: FiniteFloat
    y: FiniteFloat


class Pose(_Record):
    x: FiniteFloat
    y: FiniteFloat
    yaw: FiniteFloat = 0.0


class Plan(_Record):
    """What a session will run: every goal ``trials_per_goal`` times (the paper: 4 goals x 4 trials)."""

    goals: list[Point] = Field(min_length=1, max_length=64)
    trials_per_goal: int = Field(4, ge=1, le=100)

    def slots(self) -> list[Slot]:
        """The planned trials in run order: round by round, each round visiting every goal once."""
        return [Slot(goal_index=g, repetition=r) for r in range(self.trials_per_goal) for g in range(len(self.goals))]


class Slot(_Record):
    goal_index: int = Field(ge=0, le=63)
    repetition: int = Field(ge=0, le=99)


class SessionCreate(_Record):
    name: Text(200, min_length=1)
    world: WorldName
    algorithm: Algorithm = Field(description="lower-cased; e.g. dqn or ddqn (Fisher's test compares these two)")
    model_id: Text(200) = ""
    model_hash: Hash = ""
    robot_namespace: Namespace = ""
    operator: Text(100) = ""
    notes: Text(5000) = ""
    goals: list[Point] | None = Field(None, min_length=1, max_length=64,
                                      description="default: the world's evaluation goals")
    trials_per_goal: int = Field(4, ge=1, le=100)


class SessionOut(_Record):
    id: int
    name: str
    world: str
    algorithm: str
    model_id: str
    model_hash: str
    robot_namespace: str
    operator: str
    notes: str
    plan: Plan
    created_at: datetime
    trials_done: int = Field(description="planned slots with a valid outcome (success, collision, timeout)")
    trials_planned: int
    next_slot: Slot | None = Field(description="the next planned trial; null once the plan is complete")


class TrialOut(_Record):
    id: int
    session_id: int
    world: str
    algorithm: str
    goal_index: int
    goal: Point
    repetition: int
    start: Pose
    started_at: datetime
    ended_at: datetime | None
    outcome: Outcome | None = Field(description="null while running; an operator's override if any")
    auto_outcome: Outcome | None = Field(description="the runner's own decision, kept when overridden")
    override_reason: str | None
    episode_time: float | None = Field(description="seconds")
    path_length: float | None = Field(description="metres")
    min_clearance: float | None = Field(description="metres from the robot centre to the nearest obstacle")
    n_commands: int | None
    shortest_path: float | None = Field(description="metres; null: straight line start-goal")

    @computed_field
    @property
    def state(self) -> Literal["running", "finished"]:
        return "running" if self.outcome is None else "finished"


class SampleOut(_Record):
    t: float = Field(description="seconds since the UNIX epoch")
    x: float
    y: float
    yaw: float
    source: str


class EventOut(_Record):
    id: int
    at: datetime
    actor: str
    kind: str
    session_id: int | None
    trial_id: int | None
    detail: dict[str, Any]


class TrialStart(_Record):
    """Which planned trial to run (default: the session's next slot)."""

    goal_index: int | None = Field(None, ge=0, le=63)
    repetition: int | None = Field(None, ge=0, le=99)
    operator: Text(100) = ""


class OperatorAction(_Record):
    operator: Text(100) = ""
    note: Text(2000) = ""


class AbortRequest(_Record):
    operator: Text(100) = ""
    reason: Text(2000) = ""


class OutcomeOverride(_Record):
    outcome: OVERRIDABLE
    reason: Text(2000, min_length=1) = Field(description="why the automatic decision was wrong (kept in the event log)")
    operator: Text(100) = ""


class Health(BaseModel):
    """``GET /api/health``."""

    status: Literal["ok"] = "ok"
    version: str
    database: str = Field(description="the database backend: sqlite or postgresql")
    runner: bool = Field(description="whether a trial runner is attached")
    running_trials: list[int]
    malformed: dict[str, int] = Field(description="payloads rejected as malformed, per Zenoh key")


class CameraFramesOut(BaseModel):
    """``GET /api/trials/{id}/camera``: what the trial recorded of the overhead camera."""

    topic: str = Field(description="the trial message topic (in the MCAP export under the robot's namespace)")
    frames: int
    bytes: int = Field(description="stored size of the frames (CDR, the JPEG inside as received)")
    times: list[float] = Field(description="capture time of each frame, UNIX seconds, in order")


class Sample(NamedTuple):
    """A pose the runner records (``t`` in seconds since the UNIX epoch, the pose's stamp)."""

    t: float
    x: float
    y: float
    yaw: float
    source: str = "tracker"


class Message(NamedTuple):
    """A ROS 2 message the runner records: ``data`` is the CDR payload as it came off the wire."""

    t: float
    topic: str  # without namespace: scan, cmd_vel, goal_pose, tracked_pose, odom
    msgtype: str  # e.g. sensor_msgs/msg/LaserScan
    data: bytes
