"""The navigation task as a standard Gymnasium environment (one copy of :class:`BatchedNavEnv`).

``gymnasium.make("arena/TurtleBot3Nav-v0", world="stage2")``. ``reset(seed=s)`` makes it behave exactly
like copy 0 of a batched env seeded ``s`` (and so like copy i of one seeded ``s - i``).
``reset(options={"pose": (x, y, yaw), "goal": (x, y)})`` starts an episode from a given pose and goal.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from domain.task import OBS_SIZE, TaskConfig
from domain.world import World
from sim.kinematics import Realism
from sim.lidar import LDS01, LidarModel
from sim.vec_env import BatchedNavEnv


class TurtleBot3NavEnv(gym.Env):
    """Discrete(n actions) angular velocities at constant speed; Box(26,) observations."""

    metadata = {"render_modes": []}

    def __init__(
        self,
        world: World | str = "stage2",
        task: TaskConfig | None = None,
        realism: Realism | None = None,
        eval_mode: bool = False,
        jitter: tuple[float, float] = (0.05, 0.1),
        lidar: LidarModel = LDS01,
        render_mode: str | None = None,
    ):
        if render_mode is not None:
            raise ValueError(f"render_mode {render_mode!r} is not supported (see sim.render for images)")
        self._env = BatchedNavEnv(world, 1, task, seed=0, realism=realism, eval_mode=eval_mode, jitter=jitter,
                                  lidar=lidar)
        self.task = self._env.task
        n_ranges, b = OBS_SIZE - 2, self._env.world.bounds
        # Robot and goal stay in the bounds; 1 m of slack covers the final step that leaves them.
        max_distance = np.hypot(b.xmax - b.xmin, b.ymax - b.ymin) + 1.0
        low = np.r_[np.zeros(n_ranges), -np.pi, 0.0].astype(np.float32)
        high = np.r_[np.full(n_ranges, lidar.range_max), np.pi, max_distance].astype(np.float32)
        self.observation_space = gym.spaces.Box(low, high, dtype=np.float32)
        self.action_space = gym.spaces.Discrete(self.task.n_actions)
        self._pending: np.ndarray | None = None  # first obs of the episode the batched env already began
        self._seeded = False

    @property
    def world(self) -> World:
        return self._env.world

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        options = dict(options or {})
        unknown = set(options) - {"pose", "goal"}
        if unknown or len(options) == 1:
            raise ValueError(f"reset options take both 'pose' and 'goal' or neither, got {sorted(options)}")
        if seed is not None or not self._seeded:
            self._env.seed(int(seed) if seed is not None else int(self.np_random.integers(2**31)))
            self._seeded, self._pending = True, None
        if options:
            obs = self._env.reset_to(0, options["pose"], options["goal"])
        elif self._pending is not None:
            obs = self._pending
        else:
            obs = self._env.reset()[0]
        self._pending = None
        return obs, self._info()

    def step(self, action):
        if not self.action_space.contains(action):
            raise ValueError(f"action {action!r} is not in {self.action_space}")
        obs, reward, terminated, truncated, info = self._env.step(np.array([action], dtype=np.int64))
        self._pending = obs[0] if terminated[0] or truncated[0] else None
        step_info = {"outcome": int(info["outcome"][0]), "pose": info["pose"][0]}
        return info["final_obs"][0], float(reward[0]), bool(terminated[0]), bool(truncated[0]), step_info

    def _info(self) -> dict[str, Any]:
        return {"outcome": 0, "pose": self._env.poses[0]}
