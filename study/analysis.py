"""A study's statistics, from the files its jobs wrote (so a report can be rebuilt without rerunning).

- Per model (algorithm, training world, seed) and evaluation world: the Table-I figures of
  :mod:`domain.stats` (successes, Wilson interval, episode time over successes and over all trials, SPL,
  collisions, timeouts).
- Across seeds, per (algorithm, world) and over all worlds: mean and interquartile mean of the success rate
  with stratified bootstrap 95 % intervals, and the probability that DDQN improves on DQN with its interval
  (rliable, Agarwal et al. 2021: seeds are the runs, worlds the tasks); the pooled Fisher test per world.
- Learning curves (success over the last 100 training episodes) with a bootstrap band across seeds, and the
  episodes each seed needed to reach 95 %.
- Overestimation: mean max-Q beside the discounted return obtained (:mod:`agent.value_log`), per algorithm
  across seeds.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from agent.metrics import read_metrics
from agent.run_files import METRICS, VALUES
from agent.value_log import read_values
from domain.stats import TableRow
from study.schedule import Plan

REPS = 20_000  # bootstrap resamples (rliable's default is 50,000; 20,000 keeps 3-digit intervals stable)
WINDOW = 100  # training episodes in the rolling success rate
TARGET = 0.95
BINS = 50  # points of a learning or value curve
POOLED_CAVEAT = ("pooling treats every trial of every seed as a draw from one policy; it ignores that seeds "
                 "differ, so its p-value is too small whenever they do (the across-seed intervals do not)")


def model_table(plan: Plan) -> pd.DataFrame:
    """One row per evaluated model and world (evaluations not on disk are left out)."""
    rows = []
    for jobs in plan.evaluations.values():
        for job in jobs:
            if not job.done():
                continue
            result = json.loads(job.out.read_text())
            row = TableRow.from_dict(result["row"]).to_dict()
            low, high = row.pop("success_ci95") or (None, None)
            rows.append({"algo": job.algo, "trained_on": job.trained_on, "seed": job.seed, "world": result["world"],
                         **row, "success_ci95_low": low, "success_ci95_high": high})
    return pd.DataFrame(rows)


def _interval(scores: dict[str, np.ndarray], seed: int = 0):
    from rliable import library as rly
    from rliable import metrics

    def aggregate(x):
        return np.array([metrics.aggregate_mean(x), metrics.aggregate_iqm(x)])

    np.random.seed(seed)  # rliable draws from numpy's global generator
    return rly.get_interval_estimates(scores, aggregate, reps=REPS)


def _improvement(a: np.ndarray, b: np.ndarray, seed: int = 0) -> tuple[float, float, float]:
    from rliable import library as rly
    from rliable import metrics

    np.random.seed(seed)
    point, ci = rly.get_interval_estimates({"pair": (a, b)}, metrics.probability_of_improvement, reps=REPS)
    return float(point["pair"]), float(ci["pair"][0][0]), float(ci["pair"][1][0])


def success_matrix(models: pd.DataFrame, algo: str, worlds: list[str]) -> np.ndarray:
    """(seeds x worlds) success rates of one algorithm."""
    pivot = models[models.algo == algo].pivot_table(index="seed", columns="world", values="success_rate")
    return pivot.reindex(columns=worlds).to_numpy(dtype=float)


def across_seeds(models: pd.DataFrame) -> pd.DataFrame:
    """Per algorithm and world (and ``all``: every world a task): mean and IQM of success with stratified
    bootstrap 95 % intervals over seeds."""
    worlds = sorted(models.world.unique())
    rows = []
    for label, cols in [*((w, [w]) for w in worlds), *([("all", worlds)] if len(worlds) > 1 else [])]:
        scores = {a: success_matrix(models, a, cols) for a in sorted(models.algo.unique())}
        scores = {a: m for a, m in scores.items() if m.size and not np.isnan(m).any()}
        if not scores:
            continue
        point, ci = _interval(scores)
        for algo, m in scores.items():
            rows.append({"world": label, "algo": algo, "seeds": m.shape[0],
                         "mean": point[algo][0], "mean_ci95_low": ci[algo][0][0], "mean_ci95_high": ci[algo][1][0],
                         "iqm": point[algo][1], "iqm_ci95_low": ci[algo][0][1], "iqm_ci95_high": ci[algo][1][1],
                         "seed_min": float(m.mean(axis=1).min()), "seed_max": float(m.mean(axis=1).max())})
    return pd.DataFrame(rows)


def comparisons(models: pd.DataFrame, a: str = "ddqn", b: str = "dqn") -> pd.DataFrame:
    """Per world (and ``all``): P(``a`` improves on ``b``) across seeds with its interval, and the pooled
    two-sided Fisher test."""
    from scipy.stats import fisher_exact

    if not {a, b} <= set(models.algo):
        return pd.DataFrame()
    worlds = sorted(models.world.unique())
    rows = []
    for label, cols in [*((w, [w]) for w in worlds), *([("all", worlds)] if len(worlds) > 1 else [])]:
        ma, mb = success_matrix(models, a, cols), success_matrix(models, b, cols)
        if ma.size == 0 or mb.size == 0 or np.isnan(ma).any() or np.isnan(mb).any():
            continue
        poi, low, high = _improvement(ma, mb)
        mine = models[models.world.isin(cols)]
        sa, na = (int(mine[mine.algo == a][k].sum()) for k in ("successes", "trials"))
        sb, nb = (int(mine[mine.algo == b][k].sum()) for k in ("successes", "trials"))
        p = float(fisher_exact([[sa, na - sa], [sb, nb - sb]])[1])
        rows.append({"world": label, "a": a, "b": b, "p_improvement": poi, "p_improvement_ci95_low": low,
                     "p_improvement_ci95_high": high, "a_successes": sa, "a_trials": na, "b_successes": sb,
                     "b_trials": nb, "pooled_fisher_p": p})
    return pd.DataFrame(rows)


@dataclass(frozen=True)
class Curves:
    """Per (algorithm, training world): x (episodes), mean and 95 % bootstrap band across seeds."""

    x: np.ndarray
    mean: np.ndarray
    low: np.ndarray
    high: np.ndarray
    seeds: int


def _band(per_seed: np.ndarray, seed: int = 0, reps: int = 2000) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mean over seeds (rows) per column, and the percentile bootstrap 95 % interval of that mean."""
    rng = np.random.default_rng(seed)
    picks = rng.integers(0, per_seed.shape[0], size=(reps, per_seed.shape[0]))
    means = per_seed[picks].mean(axis=1)
    return per_seed.mean(axis=0), np.percentile(means, 2.5, axis=0), np.percentile(means, 97.5, axis=0)


def _rolling_success(run: Path) -> np.ndarray:
    success = np.array([r.outcome == "success" for r in read_metrics(run / METRICS)], dtype=float)
    return pd.Series(success).rolling(WINDOW, min_periods=1).mean().to_numpy()


def episodes_to_target(run: Path) -> int | None:
    """The training episodes after which the success of the last 100 first reached 95 % (None: never)."""
    rolling = _rolling_success(run)
    reached = np.flatnonzero((rolling >= TARGET) & (np.arange(len(rolling)) >= WINDOW - 1))
    return int(reached[0]) + 1 if len(reached) else None


def _binned(values: np.ndarray, bins: int) -> np.ndarray:
    edges = np.linspace(0, len(values), bins + 1).astype(int)
    return np.array([values[a:b].mean() for a, b in zip(edges[:-1], edges[1:])])


def training_tables(plan: Plan) -> tuple[pd.DataFrame, dict, dict]:
    """(per-run table: episodes to 95 % and the overestimation gap, learning curves, value curves)."""
    runs, success, values = [], {}, {}
    for job in plan.trainings:
        if not job.done():
            continue
        group = (job.algo, job.world)
        curve = _rolling_success(job.out)
        value_rows = read_values(job.out / VALUES)
        q = np.array([v.q_max_mean for v in value_rows])
        g = np.array([v.return_mean for v in value_rows])
        late = slice(int(0.8 * len(q)), None)  # the last fifth of training
        runs.append({"algo": job.algo, "trained_on": job.world, "seed": job.seed, "episodes": len(curve),
                     "episodes_to_95": episodes_to_target(job.out), "final_success_100": float(curve[-1]),
                     "q_max_mean_late": float(q[late].mean()), "return_mean_late": float(g[late].mean()),
                     "overestimation_late": float((q - g)[late].mean())})
        bins = min(BINS, len(curve))
        success.setdefault(group, []).append(_binned(curve, bins))
        values.setdefault(group, []).append((_binned(q, bins), _binned(g, bins), len(curve)))
    learning = {}
    for group, per_seed in success.items():
        n = min(len(c) for c in per_seed)
        episodes = max(r["episodes"] for r in runs if (r["algo"], r["trained_on"]) == group)
        learning[group] = Curves(np.linspace(episodes / n, episodes, n), *_band(np.array([c[:n] for c in per_seed])),
                                 len(per_seed))
    value_curves = {}
    for group, per_seed in values.items():
        n = min(len(q) for q, _, _ in per_seed)
        x = np.linspace(per_seed[0][2] / n, per_seed[0][2], n)
        value_curves[group] = (Curves(x, *_band(np.array([q[:n] for q, _, _ in per_seed])), len(per_seed)),
                               Curves(x, *_band(np.array([g[:n] for _, g, _ in per_seed])), len(per_seed)))
    return pd.DataFrame(runs), learning, value_curves
