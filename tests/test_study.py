"""`arena study`: the jobs, their resumption, the local pool and Ray (local mode) running the same code,
and the statistics and report built from what the jobs wrote."""

from __future__ import annotations

import json
import subprocess

import numpy as np
import pandas as pd
import pytest
from helpers import PYTHON, REPO

from agent.metrics import read_metrics
from agent.run_files import CHECKPOINT, METRICS
from agent.train import train
from agent.value_log import read_values
from bench.study import summary
from study import analysis
from study.executors import RayExecutor
from study.jobs import DONE
from study.schedule import plan_jobs, run_plan
from study.spec import StudySpec, load_or_store

TINY = dict(algos=("dqn", "ddqn"), worlds=("stage1",), seeds=2, episodes=24, trials=2)


def _tiny_spec(**over) -> StudySpec:
    return StudySpec(**{**TINY, **over})


def _study(out, *extra):
    return subprocess.run([PYTHON, "-m", "arena.cli", "study", "--algos", "dqn", "ddqn", "--worlds", "stage1",
                           "--seeds", "2", "--episodes", "24", "--trials", "2", "--workers", "2", "--no-progress",
                           "--out", str(out), *extra], cwd=REPO, capture_output=True, text=True, timeout=600)


def test_study_trains_evaluates_reports_and_resumes(tmp_path):
    out = tmp_path / "tiny"
    first = _study(out)
    assert first.returncode == 0, first.stderr[-3000:]
    assert "4 trainings, 4 evaluations" in first.stdout
    assert "8 jobs run, 0 already done, 0 failed" in first.stdout
    report = (out / "report.md").read_text()
    assert "## What the numbers say" in report and "figures/overestimation.png" in report
    for name in ("models", "across_seeds", "comparisons", "training"):
        for ext in ("csv", "json", "tex"):
            assert (out / "tables" / f"{name}.{ext}").stat().st_size > 0
    assert (out / "figures" / "learning_curves.png").stat().st_size > 10_000
    # every figure of the per-model table follows from the trials beside it
    models, trials = pd.read_csv(out / "tables" / "models.csv"), pd.read_csv(out / "tables" / "trials.csv")
    assert len(models) == 4 and len(trials) == 4 * 4 * 2
    for _, m in models.iterrows():
        mine = trials[(trials.algo == m.algo) & (trials.seed == m.seed)]
        assert m.trials == len(mine) and m.successes == (mine.outcome == "success").sum()
        assert m.episode_time_all_mean == pytest.approx(mine.episode_time.mean())
    assert "\\toprule" in (out / "tables" / "models.tex").read_text()
    # the benchmark summary reads the same tables and judges the time target on the measured wall time
    text = summary(out)
    assert "| stage1 |" in text and "Target <= 90 min wall: meets (measured wall time)" in text
    # a rerun skips everything; another study in the same folder is refused
    again = _study(out)
    assert again.returncode == 0 and "0 jobs run, 8 already done" in again.stdout
    other = _study(out, "--protocol", "paper")
    assert other.returncode == 2 and "holds another study" in other.stderr


def test_a_killed_training_resumes_from_its_checkpoint(tmp_path):
    spec = load_or_store(_tiny_spec(algos=("ddqn",), seeds=1), tmp_path)
    plan = plan_jobs(spec, tmp_path)
    job = plan.trainings[0]
    calls = {"n": 0}

    def killed() -> bool:  # what a kill leaves: a checkpoint part-way and no done.json
        calls["n"] += 1
        return calls["n"] > 40

    from agent.config import TrainConfig

    partial = train(TrainConfig.from_dict(job.config), job.out, stop=killed, progress_bar=False)
    assert 0 < partial.episodes < 24 and (job.out / CHECKPOINT).exists() and not job.done()
    with ThreadPool() as pool:
        outcome = run_plan(plan, pool, progress=False)
    assert outcome.ran == 2 and not outcome.failed and job.done()
    assert [r.episode for r in read_metrics(job.out / METRICS)] == list(range(24))
    assert len(read_values(job.out / "values.csv")) == 24
    assert json.loads((job.out / DONE).read_text())["episodes"] == 24


def test_ray_local_mode_runs_the_same_jobs_with_the_same_results(tmp_path):
    spec = _tiny_spec(algos=("dqn",), seeds=1)
    results = []
    for name, executor in (("pool", ThreadPool()), ("ray", RayExecutor(local_mode=True, workers=1))):
        out = tmp_path / name
        plan = plan_jobs(load_or_store(spec, out), out)
        with executor:
            assert not run_plan(plan, executor, progress=False).failed
        results.append(analysis.model_table(plan).drop(columns=[]))
    pd.testing.assert_frame_equal(*results)  # training and evaluation are deterministic for their seeds


class ThreadPool:
    """The in-process executor the tests use beside the real process pool (same submit/Future interface)."""

    def __init__(self) -> None:
        from concurrent.futures import ThreadPoolExecutor

        self._pool = ThreadPoolExecutor(max_workers=1)

    def submit(self, fn, *args):
        return self._pool.submit(fn, *args)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self._pool.shutdown()


def _models(dqn: list[float], ddqn: list[float], world: str = "stage1", trials: int = 100) -> pd.DataFrame:
    rows = []
    for algo, rates in (("dqn", dqn), ("ddqn", ddqn)):
        for seed, rate in enumerate(rates, start=1):
            rows.append({"algo": algo, "seed": seed, "world": world, "success_rate": rate,
                         "successes": round(rate * trials), "trials": trials})
    return pd.DataFrame(rows)


def test_across_seed_statistics():
    models = _models([0.5, 0.6, 0.55, 0.4, 0.5], [0.9, 1.0, 0.95, 0.9, 1.0])
    across = analysis.across_seeds(models).set_index("algo")
    assert across.loc["ddqn", "mean"] == pytest.approx(0.95) and across.loc["dqn", "iqm"] == pytest.approx(0.5167, abs=1e-3)
    assert across.loc["ddqn", "mean_ci95_low"] <= 0.95 <= across.loc["ddqn", "mean_ci95_high"]
    assert across.loc["ddqn", "mean_ci95_low"] > across.loc["dqn", "mean_ci95_high"]
    better = analysis.comparisons(models).iloc[0]
    assert better.p_improvement == 1.0 and better.p_improvement_ci95_low == 1.0  # every DDQN seed beats every DQN seed
    assert better.a_successes == 475 and better.b_successes == 255 and better.pooled_fisher_p < 1e-10
    tied = analysis.comparisons(_models([0.5] * 5, [0.5] * 5)).iloc[0]
    assert tied.p_improvement == 0.5 and tied.pooled_fisher_p == 1.0


def test_episodes_to_target(tmp_path):
    outcomes = ["collision"] * 150 + ["success"] * 300
    with open(tmp_path / METRICS, "w") as f:
        f.write("episode,return,outcome,steps,epsilon,loss,env_steps,wall_s\n")
        for i, o in enumerate(outcomes):
            f.write(f"{i},1,{o},10,0.1,,{i},{i}\n")
    # the last 100 reach 95 % success once 95 of them are successes: episode 150 + 95
    assert analysis.episodes_to_target(tmp_path) == 245
    assert np.isclose(analysis._rolling_success(tmp_path)[-1], 1.0)
