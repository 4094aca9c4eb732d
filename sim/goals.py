"""Training goals: where the simulator's episodes aim when no goal is pinned.

Real trials aim at a world's ``evaluation_goals``; training draws goals at random in its
``training_goals`` rectangle, by the rules of :class:`GoalSampler`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from domain.task import in_bounds

if TYPE_CHECKING:
    from domain.world import World

MIN_GOAL_DISTANCE = 0.5  # m: training goals closer than this to the start are redrawn


class GoalSampler:
    """Training goals: uniform in the world's ``training_goals`` rectangle, inside the bounds, at least
    the region's ``clearance`` from every obstacle and :data:`MIN_GOAL_DISTANCE` from the start (training
    episodes all start at the spawn). Candidates are drawn and checked in batches."""

    BATCH = 64
    MAX_EMPTY_BATCHES = 50

    def __init__(self, world: World, start=None, min_start_distance: float = MIN_GOAL_DISTANCE):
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
