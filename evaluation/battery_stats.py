"""Success and episode time against the battery: does a draining pack bias the comparison?

Every counted trial (success, collision, timeout) with a known starting voltage is one point; per algorithm
the trials are also binned by ``battery_start`` (``BIN`` volts wide) with their success rate (Wilson 95 %
interval, as Table I) and the mean episode time of their successes. ``GET /api/stats/battery`` serves it; the
dashboard plots it beside Table I.
"""

from __future__ import annotations

import math
from collections import defaultdict
from collections.abc import Iterable
from typing import Annotated

from pydantic import BaseModel, Field

from domain.stats import wilson_interval
from evaluation.schemas import COUNTED, TrialOut

BIN = 0.2  # V


class BatteryPoint(BaseModel):
    trial_id: int
    session_id: int
    world: str
    algorithm: str
    outcome: str
    battery_start: float
    battery_end: float | None
    episode_time: float | None


class BatteryBin(BaseModel):
    algorithm: str
    low: float = Field(description="volts, inclusive")
    high: float = Field(description="volts, exclusive")
    trials: int
    successes: int
    success_rate: float
    success_ci95: Annotated[list[float], Field(min_length=2, max_length=2)]
    episode_time_mean: float | None = Field(description="seconds, over the bin's successes")


class BatteryStats(BaseModel):
    bin_width: float
    points: list[BatteryPoint]
    bins: list[BatteryBin]
    without_battery: int = Field(description="counted trials with no battery reading (not in points or bins)")


def compute(trials: Iterable[TrialOut], bin_width: float = BIN) -> BatteryStats:
    counted = [t for t in trials if t.outcome in COUNTED]
    known = [t for t in counted if t.battery_start is not None]
    points = [BatteryPoint(trial_id=t.id, session_id=t.session_id, world=t.world, algorithm=t.algorithm,
                           outcome=t.outcome.value, battery_start=t.battery_start, battery_end=t.battery_end,
                           episode_time=t.episode_time) for t in known]
    groups: dict[tuple[str, int], list[TrialOut]] = defaultdict(list)
    for t in known:
        groups[(t.algorithm, math.floor(t.battery_start / bin_width + 1e-9))].append(t)
    bins = []
    for (algorithm, k), group in sorted(groups.items()):
        wins = [t for t in group if t.outcome.value == "success"]
        times = [t.episode_time for t in wins if t.episode_time is not None]
        low, high = wilson_interval(len(wins), len(group))
        bins.append(BatteryBin(algorithm=algorithm, low=round(k * bin_width, 6), high=round((k + 1) * bin_width, 6),
                               trials=len(group), successes=len(wins), success_rate=len(wins) / len(group),
                               success_ci95=[low, high], episode_time_mean=sum(times) / len(times) if times else None))
    return BatteryStats(bin_width=bin_width, points=points, bins=bins, without_battery=len(counted) - len(known))
