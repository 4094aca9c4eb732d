"""Task rules: what the agent observes, when an episode ends, what it earns, and how it ended.

Presets: :meth:`TaskConfig.paper` (the paper's numbers) and :meth:`TaskConfig.released` (the released
code's 0.35 m goal radius and 0.18 m collision distance); :func:`task_config` picks one by the name a run
or a model file records. Rewards are sparse: ``reward_goal`` on arrival, ``reward_collision`` on a
collision, 0 otherwise. Reaching ``max_steps`` truncates an episode; it is not a termination.

:class:`Outcome` is the one vocabulary of how an episode or a trial ended, shared by the simulator, the
training metrics (``episodes.csv``), the evaluation service's database and its statistics. Batched steps
report it per robot as an int8 code (:attr:`Outcome.code`, :data:`RUNNING` while the episode goes on).

Where training goals come from is the simulator's business (``sim.goals``); real trials aim at the world's
``evaluation_goals``.
"""

from __future__ import annotations

import enum
from typing import TYPE_CHECKING, Annotated

import numpy as np
from pydantic import Field

from domain.config import FrozenConfig
from domain.geometry import wrap_angle

if TYPE_CHECKING:
    from domain.world import World

OBS_SIZE = 26  # 24 ranges, heading, distance
RUNNING = 0  # the step code of a robot whose episode goes on


class Outcome(enum.StrEnum):
    """How an episode or a trial ended. The simulator's episodes end in the first three; ``aborted`` and
    ``interrupted`` happen only to real trials (an operator stopped it; the service stopped, the tracker
    lost the robot or the agent went away while it ran)."""

    success = "success"
    collision = "collision"
    timeout = "timeout"
    aborted = "aborted"
    interrupted = "interrupted"

    @property
    def code(self) -> int:
        """The int8 code a batched step reports for an episode that ended so (``info["outcome"]``)."""
        try:
            return _CODES[self]
        except KeyError:
            raise ValueError(f"a simulated episode never ends {self.value!r}") from None

    @classmethod
    def of_code(cls, code: int) -> Outcome:
        """The outcome a step code stands for (not :data:`RUNNING`)."""
        try:
            return _OF_CODE[int(code)]
        except KeyError:
            raise ValueError(f"step code {code} is not an ended episode's outcome") from None


_CODES = {Outcome.success: 1, Outcome.collision: 2, Outcome.timeout: 3}
_OF_CODE = {code: outcome for outcome, code in _CODES.items()}


class TaskConfig(FrozenConfig):
    goal_radius: float = Field(0.25, gt=0)  # m, arrival when the robot centre is closer to the goal
    collision_distance: float = Field(0.12, gt=0)  # m, collision when the clearance or any observed range is below
    max_steps: int = Field(500, ge=1, strict=True)
    reward_goal: float = 200.0
    reward_collision: float = -20.0
    dt: float = Field(0.2, gt=0)  # s per control step
    linear_speed: float = 0.15  # m/s, constant forward speed
    actions: Annotated[tuple[float, ...], Field(min_length=1)] = (-1.5, -0.75, 0.0, 0.75, 1.5)  # rad/s, one per action

    @classmethod
    def paper(cls) -> TaskConfig:
        return cls()

    @classmethod
    def released(cls) -> TaskConfig:
        return cls(goal_radius=0.35, collision_distance=0.18)

    @property
    def n_actions(self) -> int:
        return len(self.actions)


def task_config(name: str) -> TaskConfig:
    """The task rules a run or a model file names: "paper" (default) or "released"."""
    return TaskConfig.released() if name == "released" else TaskConfig.paper()


def observe(ranges: np.ndarray, poses: np.ndarray, goals: np.ndarray) -> np.ndarray:
    """Observations (N, 26) float32 ``[r_0 .. r_23, heading, distance]`` from ranges (N, 24), poses
    (N, 3) and goals (N, 2); heading = goal bearing minus yaw wrapped to [-pi, pi)."""
    if np.shape(ranges)[-1:] != (OBS_SIZE - 2,):
        raise ValueError(f"expected {OBS_SIZE - 2} ranges per observation, got shape {np.shape(ranges)}")
    dx, dy = goals[:, 0] - poses[:, 0], goals[:, 1] - poses[:, 1]
    out = np.empty((len(poses), OBS_SIZE), dtype=np.float32)
    out[:, :-2] = ranges
    out[:, -2] = wrap_angle(np.arctan2(dy, dx) - poses[:, 2])
    out[:, -1] = np.hypot(dx, dy)
    return out


def in_bounds(world: World, xy: np.ndarray) -> np.ndarray:
    """Whether each point (N, 2+) lies inside the world's bounds (N,)."""
    b = world.bounds
    inside = (xy[:, :2] >= (b.xmin, b.ymin)) & (xy[:, :2] <= (b.xmax, b.ymax))
    return inside[:, 0] & inside[:, 1]


def judge(task: TaskConfig, clearance: np.ndarray, obs: np.ndarray, inside: np.ndarray, steps: np.ndarray,
          nearest: np.ndarray | None = None):
    """``(outcome (N,) int8, reward (N,) float32, terminated (N,), truncated (N,))`` of a step, from the
    clearance after it, the observation it produced, whether the robot is still inside the bounds, the
    episode step count and ``nearest``, the smallest real return among the observed beams (default: the
    observation's smallest range). ``outcome`` is :data:`RUNNING` or an :attr:`Outcome.code`. A collision
    wins over an arrival on the same step; an arrival on the last step is a success, not a timeout."""
    nearest = obs[:, :-2].min(axis=1) if nearest is None else nearest
    collision = np.minimum(clearance, nearest) < task.collision_distance
    collision |= ~inside
    success = obs[:, -1] < task.goal_radius
    success &= ~collision
    terminated = success | collision
    truncated = steps >= task.max_steps
    truncated &= ~terminated
    outcome = success.view(np.int8) + np.int8(_COLLISION) * collision.view(np.int8)  # success's code is 1
    outcome += np.int8(_TIMEOUT) * truncated.view(np.int8)
    reward = np.where(collision, np.float32(task.reward_collision), np.float32(0))
    reward[success] = task.reward_goal
    return outcome, reward, terminated, truncated


_COLLISION, _TIMEOUT = Outcome.collision.code, Outcome.timeout.code
