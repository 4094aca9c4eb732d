"""The paper's evaluation protocol: each of a world's evaluation goals, ``trials`` times, from the jittered
spawn, one episode per trial, with a greedy (``epsilon = 0``) or epsilon-greedy policy.

Defaults are the ones a real trial is predicted by: the realistic LDS-01 and actuation models
(:class:`Conditions`) and starts jittered by +-0.25 m and +-30 deg (:data:`DEFAULT_JITTER`), so the trials
of one goal are distinct runs, not near duplicates of one.

All trials run at once as copies of one batched env (copy k aims at goal ``k // trials``). Episode time is
simulated seconds (steps x dt). Time and path length are averaged over *successful* trials, as Table I
reports the time to reach the goal; the figures are :mod:`domain.stats`' (the service's too).
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np
import torch

from agent.config import GENERATED
from agent.exploration import epsilon_greedy
from agent.model_file import QModel, check_model, reduction_of
from domain.stats import TableRow, TrialResult, format_table
from domain.task import Outcome

log = logging.getLogger(__name__)
DEFAULT_JITTER = (0.25, math.radians(30))  # m, rad: uniform start jitter of an evaluation


@dataclass(frozen=True)
class Conditions:
    """The sensor and actuation an evaluation runs under: the realistic models by default, ``ideal`` for the
    paper's simulator; ``latency`` (s), ``dropout`` (per-beam probability) and ``noise`` (x the range noise)
    override the realistic defaults (the robustness benchmark's axes)."""

    ideal: bool = False
    latency: float | None = None
    dropout: float | None = None
    noise: float = 1.0

    def models(self):
        from sim.kinematics import Realism
        from sim.lidar import LidarModel

        if self.ideal:
            return LidarModel.ideal().scaled(self.noise, self.dropout), Realism()
        realism = Realism.realistic() if self.latency is None else Realism.realistic(latency=self.latency)
        return LidarModel.realistic().scaled(self.noise, self.dropout), realism

    def describe(self) -> str:
        parts = ["ideal sensor and actuation" if self.ideal else "realistic LDS-01 and actuation"]
        parts += [f"latency {self.latency:g} s"] if self.latency is not None else []
        parts += [f"dropout {self.dropout:.0%}"] if self.dropout is not None else []
        parts += [f"noise x{self.noise:g}"] if self.noise != 1.0 else []
        return ", ".join(parts)


@dataclass
class Trial:
    goal_index: int
    outcome: str
    steps: int
    path: np.ndarray  # (T + 1, 2) positions, start included

    @property
    def path_length(self) -> float:
        return float(np.hypot(*np.diff(self.path, axis=0).T).sum())


def run_trials(model: QModel, world, task, trials: int = 25, epsilon: float = 0.0, seed: int = 0,
               goals: list | None = None, conditions: Conditions = Conditions(),
               jitter: tuple[float, float] = DEFAULT_JITTER, warn_other_world: bool = True) -> list[Trial]:
    """Play ``trials`` episodes per goal (default: the world's evaluation goals); a model trained on another
    shipped world is warned about unless ``warn_other_world`` is off."""
    from sim.vec_env import BatchedNavEnv

    if trials < 1:
        raise ValueError(f"--trials must be >= 1, got {trials}")
    if not 0.0 <= epsilon <= 1.0:
        raise ValueError(f"--epsilon must be in [0, 1], got {epsilon}")
    check_model(model, task, world.name if warn_other_world and model.world != GENERATED else None)
    goals = np.asarray(goals if goals is not None else world.evaluation_goals, dtype=float)
    n = len(goals) * trials
    lidar, realism = conditions.models()
    env = BatchedNavEnv(world, n_envs=n, task=task, seed=seed, eval_mode=True, jitter=jitter, lidar=lidar,
                        realism=realism, observation=reduction_of(model))
    env.set_goals(np.repeat(goals, trials, axis=0))
    obs = env.reset()
    rng = np.random.default_rng(seed)
    paths = [[p[:2].copy()] for p in env.poses]
    outcome = np.zeros(n, dtype=np.int8)
    steps = np.zeros(n, dtype=np.int64)
    with torch.inference_mode():
        while not outcome.all():
            greedy = model.network(torch.from_numpy(obs)).argmax(dim=1).numpy()
            actions = epsilon_greedy(greedy, epsilon, task.n_actions, rng)
            obs, _, _, _, info = env.step(actions)
            running = np.flatnonzero(outcome == 0)
            for i in running:
                paths[i].append(info["pose"][i, :2].copy())
            steps[running] += 1
            outcome[running] = info["outcome"][running]
    return [Trial(int(k // trials), Outcome.of_code(outcome[k]), int(steps[k]), np.asarray(paths[k])) for k in range(n)]


FIELDS = ("trials", "successes", "success_rate", "collisions", "timeouts", "episode_time_mean", "episode_time_std",
          "path_length_mean")  # what a row of `arena evaluate --json` holds (domain.stats.TableRow's names)


def table_row(trials: list[Trial], dt: float) -> TableRow:
    return TableRow.from_trials(TrialResult(t.outcome, t.steps * dt, t.path_length) for t in trials)


def summarise(trials: list[Trial], dt: float) -> dict:
    """The Table-I figures of a set of trials (success rate 0-1; times in simulated seconds; the time's std
    is the sample std, None under two successes)."""
    row = table_row(trials, dt).to_dict()
    return {**{name: row[name] for name in FIELDS}, "success_rate": row["success_rate"] or 0.0}


def evaluation_row(trials: list[Trial], goals, dt: float, **context) -> dict:
    """The whole row plus one row per goal (under ``goals``), with ``context`` (model, world, ...) first."""
    per_goal = []
    for k, goal in enumerate(goals):
        mine = [t for t in trials if t.goal_index == k]
        per_goal.append({"goal": [float(goal[0]), float(goal[1])], **summarise(mine, dt)})
    return {**context, **summarise(trials, dt), "goals": per_goal}


def _title(row: dict, what: str) -> str:
    parts = [row["conditions"]] if row.get("conditions") else []
    if row.get("jitter"):
        parts.append(f"start jitter +-{row['jitter'][0]:g} m, +-{row['jitter'][1]:g} deg")
    per_goal = f" ({row['trials_per_goal']} per goal)" if row.get("trials_per_goal") else ""
    return (f"{row.get('algorithm', '?').upper()} {what} ({row['trials']} trials{per_goal}, epsilon {row.get('epsilon', 0)}"
            f"{''.join(f'; {p}' for p in parts)})")


def format_evaluation(row: dict) -> str:
    """An evaluation row (:func:`evaluation_row`) as text: a Table-I line per goal and overall."""
    lines = [(f"goal ({g['goal'][0]:g}, {g['goal'][1]:g})", TableRow.from_dict(g)) for g in row["goals"]]
    return format_table([*lines, ("all", TableRow.from_dict(row))], title=_title(row, f"on {row.get('world', '?')}"))


def format_worlds(rows: list[dict], overall: dict) -> str:
    """One Table-I line per world and the overall line, for an evaluation over a set of worlds."""
    lines = [(r["world"], TableRow.from_dict(r)) for r in rows]
    return format_table([*lines, ("all", TableRow.from_dict(overall))], title=_title(overall, f"over {len(rows)} worlds"),
                        label="world")


def evaluate_worlds(model: QModel, worlds: list, task, trials: int, epsilon: float, seed: int,
                    conditions: Conditions = Conditions(), jitter: tuple[float, float] = DEFAULT_JITTER,
                    context: dict | None = None):
    """``(rows, overall, trials by world name)``: one evaluation row per world and the pooled summary."""
    from tqdm import tqdm

    rows, everything, trials_of = [], [], {}
    if len(worlds) > 1 and model.world != GENERATED:
        log.warning("%s was trained on %r; evaluating it on %d worlds", model.source,
                                            model.world, len(worlds))
    for world in tqdm(worlds, desc="evaluate", unit="world", disable=len(worlds) < 2, leave=False):
        played = run_trials(model, world, task, trials=trials, epsilon=epsilon, seed=seed, conditions=conditions,
                            jitter=jitter, warn_other_world=len(worlds) == 1)
        trials_of[world.name] = played
        everything += played
        rows.append(evaluation_row(played, world.evaluation_goals, task.dt, **(context or {}), world=world.name))
    overall = {**(context or {}), "world": ",".join(w.name for w in worlds), **summarise(everything, task.dt)}
    return rows, overall, trials_of
