"""Statistics of the service's trials per world x algorithm: Table I (:mod:`domain.stats`, the definition
`arena evaluate` uses too) and, beyond it, DQN vs DDQN compared. A trial counts under the algorithm of the
model that drove it, so a session of two models gives one row per model (each row lists its model ids).

Definitions (also returned with every result, so a reader of an export knows them):

- Trials counted: outcome success, collision or timeout. Aborted and interrupted trials are excluded
  (an operator who judges an aborted trial a collision overrides its outcome).
- Success rate with a Wilson score 95 % interval (``scipy.stats.binomtest(...).proportion_ci``).
- Episode time: mean and sample standard deviation (ddof=1) over successful trials, as in Table I, and
  over every counted trial (``episode_time_all_*``), as the paper's released code logged it.
- SPL (Anderson et al. 2018, "On evaluation of embodied navigation agents"): mean over counted trials of
  S_i * l_i / max(p_i, l_i), with l_i the trial's ``shortest_path`` if the runner gave one, else the
  straight-line distance from the start pose to the goal, and p_i the driven path length.
- Mean path length over successful trials.
- DQN vs DDQN in the same world: Fisher's exact test (two-sided) on the 2x2 success/failure counts.
"""

from __future__ import annotations

import functools
import math
from collections import defaultdict
from collections.abc import Iterable
from typing import Annotated

from pydantic import BaseModel, Field
from scipy.stats import fisher_exact

from domain import fisher_power
from domain.json_safe import finite
from domain.stats import TableRow, TrialResult
from evaluation.schemas import TrialOut

DEFINITIONS = [
    "trials: outcomes success, collision and timeout; aborted and interrupted trials are excluded",
    "success_ci95: [low, high] of the Wilson score interval, 95 %",
    "episode_time_mean/std: over successful trials; std is the sample standard deviation (ddof=1)",
    "episode_time_all_mean/std: over every counted trial (collisions and timeouts included), sample std",
    "spl: success weighted by path length (Anderson et al. 2018); shortest path = the trial's shortest_path "
    "if given, else the straight-line start-goal distance",
    "path_length_mean: over successful trials",
    "fisher: two-sided Fisher's exact test on success/failure counts of DQN vs DDQN in the same world; power: its "
    "exact power at these trial counts were the observed success rates the true ones",
]
COMPARED = ("dqn", "ddqn")


class StatsRow(BaseModel):
    world: str
    algorithm: str
    trials: int
    successes: int
    success_rate: float | None
    success_ci95: Annotated[list[float], Field(min_length=2, max_length=2)] | None  # [low, high]
    episode_time_mean: float | None
    episode_time_std: float | None
    episode_time_all_mean: float | None = None
    episode_time_all_std: float | None = None
    spl: float | None
    path_length_mean: float | None
    collisions: int
    timeouts: int
    excluded: int  # aborted + interrupted
    models: list[str] = Field(default_factory=list, description="the model ids of the row's trials")


class FisherComparison(BaseModel):
    world: str
    a: str
    b: str
    a_successes: int
    a_failures: int
    b_successes: int
    b_failures: int
    odds_ratio: float | None  # None where it is infinite or undefined
    p_value: float
    power: float | None = None  # of this test at these trial counts, were the observed rates the true ones


class Plan(BaseModel):
    """``/api/stats/plan``: what ``arena study plan --json`` prints (:func:`domain.fisher_power.plan`)."""

    p1: float
    p2: float
    alpha: float
    power: float
    test: str
    trials_per_algorithm: int | None  # None: equal rates, or not within the search limit
    power_at_trials: float | None
    power_holds_up_to: int | None
    paper_trials: int
    paper_power: float


PLAN_LIMIT = 300  # trials per algorithm searched by /api/stats/plan


@functools.lru_cache(maxsize=512)
def plan(p1: float, p2: float, alpha: float, power: float) -> Plan:
    """The trials an exact Fisher test needs to tell ``p1`` from ``p2`` (cached: the dashboard asks per world)."""
    return Plan(**fisher_power.plan(p1, p2, alpha=alpha, power=power, limit=PLAN_LIMIT))


class Stats(BaseModel):
    rows: list[StatsRow]
    comparisons: list[FisherComparison]
    definitions: list[str] = DEFINITIONS


def shortest_path(trial: TrialOut) -> float:
    """SPL's l_i: the runner's ``shortest_path`` if it gave one, else the straight line start-goal."""
    if trial.shortest_path is not None:
        return trial.shortest_path
    return math.hypot(trial.goal.x - trial.start.x, trial.goal.y - trial.start.y)


def row(world: str, algorithm: str, trials: list[TrialOut]) -> StatsRow:
    """The Table-I row of finished trials."""
    table = TableRow.from_trials(TrialResult(str(t.outcome), t.episode_time, t.path_length, shortest_path(t))
                                 for t in trials)
    models = sorted({t.model_id for t in trials if t.model_id})
    return StatsRow(world=world, algorithm=algorithm, models=models, **table.to_dict())


def fisher(world: str, a: StatsRow, b: StatsRow) -> FisherComparison:
    counts = {"a_successes": a.successes, "a_failures": a.trials - a.successes,
              "b_successes": b.successes, "b_failures": b.trials - b.successes}
    odds, p = fisher_exact([[counts["a_successes"], counts["a_failures"]], [counts["b_successes"], counts["b_failures"]]],
                           alternative="two-sided")
    power = fisher_power.fisher_power(a.successes / a.trials, b.successes / b.trials, a.trials, b.trials)
    return FisherComparison(world=world, a=a.algorithm, b=b.algorithm, **counts,
                            odds_ratio=finite(float(odds)), p_value=float(p), power=power)


def compute(trials: Iterable[TrialOut]) -> Stats:
    """Rows sorted by world then algorithm; finished trials only (running ones are ignored)."""
    groups: dict[tuple[str, str], list[TrialOut]] = defaultdict(list)
    for t in trials:
        if t.outcome is not None:
            groups[(t.world, t.algorithm)].append(t)
    rows = [row(w, a, ts) for (w, a), ts in sorted(groups.items())]
    comparisons = []
    for world in sorted({r.world for r in rows}):
        by_name = {r.algorithm.lower(): r for r in rows if r.world == world}
        if all(name in by_name for name in COMPARED) and all(by_name[n].trials for n in COMPARED):
            comparisons.append(fisher(world, *(by_name[n] for n in COMPARED)))
    return Stats(rows=rows, comparisons=comparisons)
