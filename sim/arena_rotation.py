"""Training across many generated arenas: G batched envs, each in its own arena, one of them moved to a
fresh arena every ``swap_every`` steps (round robin), behind the batched env's interface.

Copies start anywhere free with any heading and aim at random goals; the sensor and actuation follow the
realistic models, randomised per episode. A copy whose arena is replaced mid-episode reports that episode
as truncated with outcome 0 (running): the learner bootstraps it like a time limit, and the trainer leaves
it out of the episode statistics.
"""

from __future__ import annotations

import numpy as np

from domain.task import TaskConfig
from sim import procgen
from sim.kinematics import Realism
from sim.lidar import LidarModel
from sim.vec_env import BatchedNavEnv, Randomisation

DEFAULT_RANDOMISATION = Randomisation()  # the default ranges; one instance, shared as the argument default


class RotatingArenas:
    """``reset() -> obs (N, 26)``; ``step(actions) -> obs, reward, terminated, truncated, info`` (as
    :class:`sim.vec_env.BatchedNavEnv`), over ``groups`` arenas of ``n_envs // groups`` copies each."""

    def __init__(self, n_envs: int, task: TaskConfig, seed: int, groups: int = 4, swap_every: int = 500,
                 lidar: LidarModel | None = None, realism: Realism | None = None,
                 randomisation: Randomisation | None = DEFAULT_RANDOMISATION, observation: str = "beam"):
        if n_envs % groups:
            raise ValueError(f"n_envs ({n_envs}) must be a multiple of groups ({groups})")
        self.n_envs, self.task, self.run_seed, self.groups, self.swap_every = n_envs, task, seed, groups, swap_every
        self.lidar = lidar or LidarModel.realistic()
        self.realism = realism or Realism.realistic()
        self.randomisation = randomisation
        self.observation = observation
        self.per_group = n_envs // groups
        self.arenas_made = 0
        self._envs = [self._new_env() for _ in range(groups)]
        self._steps = 0

    def _new_env(self) -> BatchedNavEnv:
        k = self.arenas_made
        self.arenas_made += 1
        world = procgen.training_world(self.run_seed, k)
        return BatchedNavEnv(world, self.per_group, task=self.task, seed=self.run_seed * 1_000_003 + k * self.per_group,
                             lidar=self.lidar, realism=self.realism, randomisation=self.randomisation,
                             random_starts=True, observation=self.observation)

    @property
    def worlds(self) -> list:
        return [env.world for env in self._envs]

    def reset(self) -> np.ndarray:
        return np.concatenate([env.reset() for env in self._envs])

    def step(self, actions):
        actions = np.asarray(actions)
        parts = [env.step(actions[g * self.per_group:(g + 1) * self.per_group]) for g, env in enumerate(self._envs)]
        obs = np.concatenate([p[0] for p in parts])
        reward = np.concatenate([p[1] for p in parts])
        terminated = np.concatenate([p[2] for p in parts])
        truncated = np.concatenate([p[3] for p in parts])
        info = {key: np.concatenate([p[4][key] for p in parts]) for key in ("final_obs", "outcome", "pose")}
        self._steps += 1
        if self._steps % self.swap_every == 0:
            g = (self._steps // self.swap_every) % self.groups
            rows = slice(g * self.per_group, (g + 1) * self.per_group)
            self._envs[g] = self._new_env()
            truncated[rows] |= ~terminated[rows]  # interrupted episodes: bootstrapped, outcome stays 0
            obs[rows] = self._envs[g].reset()
        return obs, reward, terminated, truncated, info
