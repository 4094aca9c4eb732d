"""Many `arena evaluate` runs at once: (model, world, conditions) jobs on a process pool, one torch thread
each, so choosing among snapshots (``arena select``) or a benchmark over every shipped model and world uses
all cores. Each job is exactly ``agent.evaluate.run_trials`` (the code behind ``arena evaluate``)."""

from __future__ import annotations

import os
from dataclasses import dataclass
from multiprocessing import get_context
from typing import TYPE_CHECKING

from agent.evaluate import DEFAULT_JITTER, Conditions

if TYPE_CHECKING:
    from domain.world import World


@dataclass(frozen=True)
class Job:
    model: str
    world: str | World  # name, path or the world itself (it travels to the worker by pickle)
    trials: int = 25  # per goal
    conditions: Conditions = Conditions()
    jitter: tuple[float, float] = DEFAULT_JITTER
    seed: int = 0


def _run(job: Job) -> dict:
    from agent.evaluate import evaluation_row, run_trials
    from agent.model_file import load_model
    from agent.networks import configure_torch_for_cpu
    from domain.task import task_config
    from domain.world import load_world

    configure_torch_for_cpu(1)
    model = load_model(job.model)
    world = load_world(job.world)
    task = task_config(model.metadata.get("task", "paper"))
    trials = run_trials(model, world, task, trials=job.trials, seed=job.seed, conditions=job.conditions,
                        jitter=job.jitter, warn_other_world=False)
    return evaluation_row(trials, world.evaluation_goals, task.dt, world=world.name)


def run_jobs(jobs: list[Job], processes: int | None = None, progress: bool = True) -> list[dict]:
    """The evaluation row of every job, in order, with a progress bar."""
    from tqdm import tqdm

    processes = max(1, min(processes or os.cpu_count() or 1, len(jobs)))
    with get_context("spawn").Pool(processes) as pool:
        return list(tqdm(pool.imap(_run, jobs), total=len(jobs), desc="evaluate", unit="job", disable=not progress))


def pooled(rows: list[dict]) -> dict:
    """Successes, trials, rate, collisions, timeouts summed over rows."""
    trials = sum(r["trials"] for r in rows)
    successes = sum(r["successes"] for r in rows)
    return {"trials": trials, "successes": successes, "success_rate": successes / trials if trials else 0.0,
            "collisions": sum(r["collisions"] for r in rows), "timeouts": sum(r["timeouts"] for r in rows)}
