"""Task rules: what the agent observes, where goals come from, when an episode ends and what it earns.

Presets: :meth:`TaskConfig.paper` (the paper's numbers) and :meth:`TaskConfig.released` (the released
code's 0.35 m goal radius and 0.18 m collision distance). Rewards are sparse: ``reward_goal`` on arrival,
``reward_collision`` on a collision, 0 otherwise. Reaching ``max_steps`` truncates an episode; it is not a
termination.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum
from typing import TYPE_CHECKING

import numpy as np

from sim.kinematics import wrap_angle

if TYPE_CHECKING:
    from sim.world import World

MIN_GOAL_DISTANCE = 0.5  # m: training goals closer than this to the start are redrawn
OBS_SIZE = 26  # 24 ranges, heading, distance


class Outcome(IntEnum):
    """How a step left its episode (``info["outcome"]``)."""

    RUNNING = 0
    SUCCESS = 1
    COLLISION = 2
    TIMEOUT = 3


@dataclass(frozen=True)
class TaskConfig:
    goal_radius: float = 0.25  # m, arrival when the robot centre is closer to the goal
    collision_distance: float = 0.12  # m, collision when the clearance or any observed range is below
    max_steps: int = 500
    reward_goal: float = 200.0
    reward_collision: float = -20.0
    dt: float = 0.2  # s per control step
    linear_speed: float = 0.15  # m/s, constant forward speed
    actions: tuple[float, ...] = (-1.5, -0.75, 0.0, 0.75, 1.5)  # rad/s, one per discrete action

    def __post_init__(self):
        for name in ("goal_radius", "collision_distance", "dt"):
            if not getattr(self, name) > 0:
                raise ValueError(f"TaskConfig.{name} must be positive, got {getattr(self, name)}")
        if not (isinstance(self.max_steps, int) and self.max_steps >= 1):
            raise ValueError(f"TaskConfig.max_steps must be a positive int, got {self.max_steps!r}")
        if len(self.actions) < 1:
            raise ValueError("TaskConfig.actions must list at least one angular velocity")
        object.__setattr__(self, "actions", tuple(float(a) for a in self.actions))

    @classmethod
    def paper(cls) -> "TaskConfig":
        return cls()

    @classmethod
    def released(cls) -> "TaskConfig":
        return cls(goal_radius=0.35, collision_distance=0.18)

    @property
    def n_actions(self) -> int:
        return len(self.actions)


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


def in_bounds(world: "World", xy: np.ndarray) -> np.ndarray:
    """Whether each point (N, 2+) lies inside the world's bounds (N,)."""
    b = world.bounds
    inside = (xy[:, :2] >= (b.xmin, b.ymin)) & (xy[:, :2] <= (b.xmax, b.ymax))
    return inside[:, 0] & inside[:, 1]


def judge(task: TaskConfig, clearance: np.ndarray, obs: np.ndarray, inside: np.ndarray, steps: np.ndarray,
          nearest: np.ndarray | None = None):
    """``(outcome (N,) int8, reward (N,) float32, terminated (N,), truncated (N,))`` of a step, from the
    clearance after it, the observation it produced, whether the robot is still inside the bounds, the
    episode step count and ``nearest``, the smallest real return among the observed beams (default: the
    observation's smallest range). A collision wins over an arrival on the same step; an arrival on the
    last step is a success, not a timeout."""
    nearest = obs[:, :-2].min(axis=1) if nearest is None else nearest
    collision = np.minimum(clearance, nearest) < task.collision_distance
    collision |= ~inside
    success = obs[:, -1] < task.goal_radius
    success &= ~collision
    terminated = success | collision
    truncated = steps >= task.max_steps
    truncated &= ~terminated
    outcome = success.view(np.int8) + np.int8(_COLLISION) * collision.view(np.int8)
    outcome += np.int8(_TIMEOUT) * truncated.view(np.int8)
    reward = np.where(collision, np.float32(task.reward_collision), np.float32(0))
    reward[success] = task.reward_goal
    return outcome, reward, terminated, truncated


_COLLISION, _TIMEOUT = int(Outcome.COLLISION), int(Outcome.TIMEOUT)


class GoalSampler:
    """Training goals: uniform in the world's ``training_goals`` rectangle, inside the bounds, at least
    the region's ``clearance`` from every obstacle and :data:`MIN_GOAL_DISTANCE` from the start (training
    episodes all start at the spawn). Candidates are drawn and checked in batches."""

    BATCH = 64
    MAX_EMPTY_BATCHES = 50

    def __init__(self, world: "World", start=None, min_start_distance: float = MIN_GOAL_DISTANCE):
        self.world = world
        region = world.training_goals
        self.low = np.array([region.xmin, region.ymin])
        self.high = np.array([region.xmax, region.ymax])
        self.clearance = region.clearance
        self.start = np.array([world.spawn.x, world.spawn.y] if start is None else start, dtype=float)[:2]
        self.min_start_distance = min_start_distance

    def draw(self, rng: np.random.Generator) -> np.ndarray:
        """The acceptable goals (M, 2), M >= 0, among one batch of candidates drawn from ``rng``."""
        goals = rng.uniform(self.low, self.high, size=(self.BATCH, 2))
        ok = in_bounds(self.world, goals)
        ok &= np.hypot(goals[:, 0] - self.start[0], goals[:, 1] - self.start[1]) >= self.min_start_distance
        ok &= self.world.obstacles.clearance(goals) >= self.clearance
        return goals[ok]

    def stream(self, rng: np.random.Generator):
        """Endless goals drawn from ``rng`` (a generator: ``next(stream)``)."""
        empty = 0
        while True:
            goals = self.draw(rng)
            empty = 0 if len(goals) else empty + 1
            if empty == self.MAX_EMPTY_BATCHES:
                raise ValueError(
                    f"{self.world.source or self.world.name}: no training goal found with clearance "
                    f"{self.clearance} m and {self.min_start_distance} m from the start; check training_goals"
                )
            yield from goals
