"""A study's jobs in dependency order: every training not yet done is submitted at once, each model's
evaluations as soon as its training finishes (those of models already trained straight away), with a
progress bar over all jobs. A failed job is reported and the others go on; rerunning the study retries it
and skips everything already done."""

from __future__ import annotations

import logging
from concurrent.futures import FIRST_COMPLETED, Future, wait
from dataclasses import dataclass, field
from pathlib import Path

from agent.run_files import MODEL
from study.jobs import EvalJob, TrainJob, run_evaluation, run_training
from study.spec import StudySpec

log = logging.getLogger(__name__)


@dataclass
class Plan:
    trainings: list[TrainJob]
    evaluations: dict[str, list[EvalJob]]  # by training key

    @property
    def jobs(self) -> int:
        return len(self.trainings) + sum(len(v) for v in self.evaluations.values())


@dataclass
class Outcome:
    ran: int = 0
    skipped: int = 0  # done by an earlier run
    failed: list[str] = field(default_factory=list)  # "job key: error"


def run_folder(out: Path, algo: str, world: str, seed: int) -> Path:
    return Path(out) / "runs" / f"{algo}_{world}_seed{seed}"


def evaluation_file(out: Path, algo: str, world: str, seed: int, eval_world: str) -> Path:
    return Path(out) / "evaluations" / f"{algo}_{world}_seed{seed}" / f"{Path(eval_world).stem}.json"


def plan_jobs(spec: StudySpec, out: Path) -> Plan:
    trainings, evaluations = [], {}
    for world in spec.training_worlds:
        for algo in spec.algos:
            for seed in range(1, spec.seeds + 1):
                job = TrainJob(algo, world, seed, spec.train_config(algo, world, seed).to_dict(),
                               run_folder(out, algo, world, seed))
                trainings.append(job)
                evaluations[job.key] = [
                    EvalJob(algo, world, seed, eval_world, job.out / MODEL, spec.trials_per_goal, spec.eval_seed,
                            evaluation_file(out, algo, world, seed, eval_world))
                    for eval_world in spec.evaluation_worlds(world)]
    return Plan(trainings, evaluations)


def run_plan(plan: Plan, executor, progress: bool = True) -> Outcome:
    """Run what is not done yet on ``executor`` (anything with ``submit(fn, *args) -> Future``)."""
    from tqdm import tqdm

    outcome = Outcome()
    pending: dict[Future, TrainJob | EvalJob] = {}
    bar = tqdm(total=plan.jobs, desc="study", unit="job", disable=not progress, dynamic_ncols=True)

    def submit_evaluations(training: TrainJob) -> None:
        for job in plan.evaluations[training.key]:
            if job.done():
                outcome.skipped += 1
                bar.update(1)
            else:
                pending[executor.submit(run_evaluation, job)] = job

    for training in plan.trainings:
        if training.done():
            outcome.skipped += 1
            bar.update(1)
            submit_evaluations(training)
        else:
            pending[executor.submit(run_training, training)] = training
    try:
        while pending:
            finished, _ = wait(list(pending), return_when=FIRST_COMPLETED)
            for future in finished:
                job = pending.pop(future)
                bar.update(1)
                try:
                    future.result()
                except Exception as exc:  # a failed job must not lose the others' results
                    outcome.failed.append(f"{job.key}: {type(exc).__name__}: {exc}")
                    log.error("study job %s failed: %s", job.key, exc)
                    if isinstance(job, TrainJob):
                        outcome.failed += [f"{e.key}: not run (its training failed)" for e in plan.evaluations[job.key]]
                        bar.update(len(plan.evaluations[job.key]))
                    continue
                outcome.ran += 1
                if isinstance(job, TrainJob):
                    submit_evaluations(job)
                bar.set_postfix_str(f"{job.key} done")
    finally:
        bar.close()
    return outcome
