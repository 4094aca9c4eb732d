"""Epsilon-greedy exploration for N env copies at once.

Schedule (arena's choice: per finished episode, so it does not depend on how many copies run in parallel)::

    epsilon(e) = max(end, start * decay ** e)      e = episodes finished so far

Fidelity: the paper states no epsilon schedule, and its released code decays epsilon per gradient step,
not per episode. The ``paper`` preset's ``start = 1.0, decay = 0.99, end = 0.05`` (the TurtleBot3 machine
learning examples' constants) is therefore arena's, applied per episode: exploration reaches its floor after
299 episodes.

``linear_steps`` (off in every preset) replaces the per-episode decay by a linear one over env steps::

    epsilon(t) = start + (end - start) * min(1, t / linear_steps)      t = env steps so far (all copies)

which is Stable-Baselines3's DQN schedule (``exploration_fraction * total_timesteps = linear_steps``), so a
benchmark can give both the same exploration as a function of the same quantity.
"""

from __future__ import annotations

import numpy as np
from pydantic import Field, model_validator

from domain.config import FrozenConfig


class EpsilonSchedule(FrozenConfig):
    start: float = Field(1.0, ge=0.0, le=1.0)
    end: float = Field(0.05, ge=0.0, le=1.0)
    decay: float = Field(0.99, gt=0.0, le=1.0)
    linear_steps: int | None = Field(None, ge=1)  # set: linear from start to end over this many env steps

    @model_validator(mode="after")
    def _end_not_above_start(self) -> EpsilonSchedule:
        if self.end > self.start:
            raise ValueError(f"epsilon end ({self.end}) must not exceed start ({self.start})")
        return self

    def __call__(self, episodes_done: int, env_steps: int) -> float:
        """Epsilon after ``episodes_done`` finished episodes and ``env_steps`` transitions (all copies)."""
        if self.linear_steps is not None:
            return self.start + (self.end - self.start) * min(1.0, env_steps / self.linear_steps)
        return max(self.end, self.start * self.decay ** episodes_done)


def epsilon_greedy(greedy: np.ndarray, epsilon: float, n_actions: int, rng: np.random.Generator) -> np.ndarray:
    """Replace each greedy action by a uniformly random one with probability ``epsilon``."""
    explore = rng.random(len(greedy)) < epsilon
    random_actions = rng.integers(0, n_actions, size=len(greedy))
    return np.where(explore, random_actions, greedy)
