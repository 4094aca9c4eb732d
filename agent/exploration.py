"""Epsilon-greedy exploration for N env copies at once.

Schedule (arena's choice: per finished episode, so it does not depend on how many copies run in parallel)::

    epsilon(e) = max(end, start * decay ** e)      e = episodes finished so far

Fidelity: the paper states no epsilon schedule, and its released code decays epsilon per gradient step,
not per episode. The ``paper`` preset's ``start = 1.0, decay = 0.99, end = 0.05`` (the TurtleBot3 machine
learning examples' constants) is therefore arena's, applied per episode: exploration reaches its floor after
299 episodes.
"""

from __future__ import annotations

import numpy as np
from pydantic import Field, model_validator

from domain.config import FrozenConfig


class EpsilonSchedule(FrozenConfig):
    start: float = Field(1.0, ge=0.0, le=1.0)
    end: float = Field(0.05, ge=0.0, le=1.0)
    decay: float = Field(0.99, gt=0.0, le=1.0)

    @model_validator(mode="after")
    def _end_not_above_start(self) -> EpsilonSchedule:
        if self.end > self.start:
            raise ValueError(f"epsilon end ({self.end}) must not exceed start ({self.start})")
        return self

    def __call__(self, episodes_done: int) -> float:
        return max(self.end, self.start * self.decay ** episodes_done)


def epsilon_greedy(greedy: np.ndarray, epsilon: float, n_actions: int, rng: np.random.Generator) -> np.ndarray:
    """Replace each greedy action by a uniformly random one with probability ``epsilon``."""
    explore = rng.random(len(greedy)) < epsilon
    random_actions = rng.integers(0, n_actions, size=len(greedy))
    return np.where(explore, random_actions, greedy)
