"""Records the store returns and the HTTP API speaks (pydantic), plus the runner's input tuples.

The same models serve the store, the API's OpenAPI schema and the exports, so a field has one name
everywhere. Text fields refuse NUL characters and unpaired surrogates, which SQLite or PostgreSQL would
otherwise reject with a server error.
"""

from __future__ import annotations

from datetime import datetime
from typing import Annotated, Any, Literal, NamedTuple

from pydantic import AfterValidator, BaseModel, ConfigDict, Field, FiniteFloat, StringConstraints, computed_field, model_validator

from domain.counterbalance import MAX_SEED, ORDERS
from evaluation.models import Outcome
from wire.keys import check_namespace

COUNTED = (Outcome.success, Outcome.collision, Outcome.timeout)  # outcomes of a valid trial
OVERRIDABLE = Literal["success", "collision", "timeout", "aborted"]
MAX_ID = 2**31 - 1  # INTEGER keys on every backend
MAX_MODELS = 8  # models one session may compare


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


Order = Literal[ORDERS]  # how a session of several models spreads them over its trials (domain.counterbalance)


class ModelRef(_Record):
    """One model of a session of several: the name the live agent knows it by (its ``--model`` argument,
    e.g. ``dqn_general``), the hash of its file (checked against the agent's, when given) and the algorithm
    label Table I files its trials under."""

    model_id: Text(200, min_length=1)
    model_hash: Hash = ""
    algorithm: Algorithm


class Plan(_Record):
    """What a session will run: every goal ``trials_per_goal`` times (the paper: 4 goals x 4 trials). A
    session of several models also stores them, its order and the resulting ``assignment`` (goal ->
    repetition -> index into ``models``), fixed when the session is created."""

    goals: list[Point] = Field(min_length=1, max_length=64)
    trials_per_goal: int = Field(4, ge=1, le=100, description="every model's trials together")
    models: list[ModelRef] = Field(default_factory=list, max_length=MAX_MODELS,
                                   description="empty: the session's one model (its model_id, algorithm)")
    order: Order | None = None
    order_seed: int | None = Field(None, ge=0, le=MAX_SEED)
    assignment: list[list[int]] | None = Field(None, description="[goal][repetition] -> index into models")

    @model_validator(mode="after")
    def _assignment_fits(self) -> Plan:
        if not self.models:
            if self.assignment is not None or self.order is not None:
                raise ValueError("an order and an assignment belong to a plan of several models")
            return self
        shape_ok = self.assignment is not None and len(self.assignment) == len(self.goals) and all(
            len(row) == self.trials_per_goal and all(0 <= m < len(self.models) for m in row) for row in self.assignment)
        if not shape_ok:
            raise ValueError(f"the assignment must give each of the {len(self.goals)} goals x {self.trials_per_goal} "
                             f"trials one of the {len(self.models)} models")
        return self

    def slots(self) -> list[Slot]:
        """The planned trials in run order: round by round, each round visiting every goal once."""
        return [Slot(goal_index=g, repetition=r) for r in range(self.trials_per_goal) for g in range(len(self.goals))]

    def model_for(self, slot: Slot) -> ModelRef | None:
        """The model that drives ``slot``; None in a session of one model (the session's own)."""
        return self.models[self.assignment[slot.goal_index][slot.repetition]] if self.models else None


class Slot(_Record):
    goal_index: int = Field(ge=0, le=63)
    repetition: int = Field(ge=0, le=99)


class SessionCreate(_Record):
    """One model (``algorithm``, ``model_id``, ``model_hash``) or several (``models``, each trial driven by
    the one ``order`` assigns it). A session of several models fills its own columns from them: algorithm
    their labels joined by ``+`` (``dqn+ddqn``), model_id their ids joined by `` + ``, model_hash empty
    (each trial stores its own model's)."""

    name: Text(200, min_length=1)
    world: WorldName
    algorithm: Algorithm | None = Field(None, description="lower-cased; e.g. dqn or ddqn (Fisher's test compares "
                                                          "these two); required unless models are given")
    model_id: Text(200) = ""
    model_hash: Hash = ""
    robot_namespace: Namespace = ""
    operator: Text(100) = ""
    notes: Text(5000) = ""
    goals: list[Point] | None = Field(None, min_length=1, max_length=64,
                                      description="default: the world's evaluation goals")
    trials_per_goal: int = Field(4, ge=1, le=100, description="with several models: all of theirs together, "
                                                              "a multiple of their number")
    models: list[ModelRef] | None = Field(None, min_length=2, max_length=MAX_MODELS,
                                          description="several models in one counterbalanced session")
    order: Order | None = Field(None, description="with models: abba (default) or random")
    order_seed: int | None = Field(None, ge=0, le=MAX_SEED,
                                   description="seed of the random order (default: drawn, and stored)")

    @model_validator(mode="after")
    def _one_model_or_several(self) -> SessionCreate:
        if self.models is None:
            if self.algorithm is None:
                raise ValueError("give the session's algorithm (with model_id), or several models")
            if self.order is not None or self.order_seed is not None:
                raise ValueError("order and order_seed apply to a session of several models")
            return self
        if self.algorithm is not None or self.model_id or self.model_hash:
            raise ValueError("give algorithm, model_id and model_hash for one model, or models for several; not both")
        for field in ("model_id", "algorithm"):
            names = [getattr(m, field) for m in self.models]
            twice = sorted({n for n in names if names.count(n) > 1})
            if twice:
                hint = " (Table I and Fisher's test split by algorithm: label them apart, e.g. ddqn and ddqn-stage2)"
                raise ValueError(f"each model needs its own {field}: {', '.join(twice)} named twice"
                                 + (hint if field == "algorithm" else ""))
        if self.trials_per_goal % len(self.models):
            raise ValueError(f"trials_per_goal ({self.trials_per_goal}) must be a multiple of the number of models "
                             f"({len(self.models)}), so that each model drives each goal equally often")
        if self.order_seed is not None and self.order != "random":
            raise ValueError("order_seed is the seed of order 'random'")
        columns = self.session_columns()
        if len(columns["algorithm"]) > 32 or len(columns["model_id"]) > 200:
            raise ValueError("the models' algorithms joined by '+' must fit 32 characters and their ids joined by "
                             "' + ' 200")
        return self

    def session_columns(self) -> dict[str, str]:
        """The session's own algorithm, model_id and model_hash (of its models, if several)."""
        if self.models is None:
            return {"algorithm": self.algorithm, "model_id": self.model_id, "model_hash": self.model_hash}
        return {"algorithm": "+".join(m.algorithm for m in self.models),
                "model_id": " + ".join(m.model_id for m in self.models), "model_hash": ""}


class Paused(_Record):
    """Why a session starts no trial until an operator resumes it."""

    reason: str = Field(description="emergency_stop or battery_low")
    at: datetime
    by: str = Field(description="who or what paused it (an operator, or the runner for a low battery)")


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
    paused: Paused | None = Field(None, description="set while the session is paused: no trial starts until "
                                                    "POST /api/sessions/{id}/resume")


class TrialOut(_Record):
    id: int
    session_id: int
    world: str
    algorithm: str = Field(description="of the model that drove it (in a session of one model, the session's)")
    model_id: str = ""
    model_hash: str = Field("", description="as the agent reported it, or the session's")
    goal_index: int
    goal: Point
    repetition: int
    start: Pose
    started_at: datetime
    ended_at: datetime | None
    outcome: Outcome | None = Field(description="null while running; an operator's override if any")
    auto_outcome: Outcome | None = Field(description="the runner's own decision, kept when overridden")
    override_reason: str | None
    episode_time: float | None = Field(description="seconds, the trial's pauses left out")
    paused_time: float | None = Field(None, description="seconds the trial was paused (its robot unseen, holding); "
                                                        "null for trials stored before pauses were")
    path_length: float | None = Field(description="metres")
    min_clearance: float | None = Field(description="metres from the robot centre to the nearest obstacle")
    n_commands: int | None
    shortest_path: float | None = Field(description="metres; null: straight line start-goal")
    battery_start: float | None = Field(None, description="battery volts as the trial started; null: none heard")
    battery_end: float | None = Field(None, description="battery volts as it ended")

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


class StopRequest(_Record):
    """An emergency stop: of one robot, or (no namespace) of every robot the service follows."""

    namespace: Namespace | None = Field(None, description="the robot to stop; null: every robot")
    operator: Text(100) = ""
    reason: Text(2000) = ""


class StopOut(_Record):
    namespaces: list[str] = Field(description="robots sent zero velocity")
    trials_aborted: list[int] = Field(description="running trials ended as aborted (reason emergency_stop)")
    sessions_paused: list[int] = Field(description="sessions of those robots, paused until resumed")
    hold_s: float = Field(description="seconds the service publishes zero Twists on each robot's cmd_vel")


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
