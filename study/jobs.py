"""One training or one evaluation of a study: plain functions of a picklable job, so a local process pool
and a Ray cluster run exactly the same code.

Resumable by construction: a training writes ``done.json`` only when its last checkpoint is on disk, and a
killed one resumes from its checkpoint (``agent.train``); an evaluation's ``evaluation.json`` appears
atomically (written beside, then renamed), so a file that exists is complete.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass
from pathlib import Path

from domain.atomic_file import write_json_atomically

DONE = "done.json"  # in a training's run folder, once it finished
EVALUATION = "evaluation.json"


@dataclass(frozen=True)
class TrainJob:
    algo: str
    world: str  # the training world (``generated`` for the general preset)
    seed: int
    config: dict  # agent.config.TrainConfig as JSON (workers rebuild it)
    out: Path  # the run folder

    @property
    def key(self) -> str:
        return f"{self.algo}/{self.world}/seed{self.seed}"

    def done(self) -> bool:
        return (self.out / DONE).exists()


@dataclass(frozen=True)
class EvalJob:
    algo: str
    trained_on: str
    seed: int
    world: str  # the evaluation world: a shipped name or a YAML path
    model: Path
    trials_per_goal: int
    eval_seed: int
    out: Path  # the evaluation.json to write

    @property
    def key(self) -> str:
        return f"{self.algo}/{self.trained_on}/seed{self.seed} on {Path(self.world).stem}"

    def done(self) -> bool:
        return self.out.exists()


def run_training(job: TrainJob) -> dict:
    """Train (or resume) one model; returns its ``done.json``."""
    from agent.config import TrainConfig
    from agent.run_files import CHECKPOINT
    from agent.train import train

    if job.done():
        return json.loads((job.out / DONE).read_text())
    config = TrainConfig.from_dict(job.config)
    started, cpu = time.monotonic(), time.process_time()
    progress = train(config, job.out, resume=(job.out / CHECKPOINT).exists(), progress_bar=False, threads=1)
    if progress.episodes < config.episodes:
        raise RuntimeError(f"{job.key}: stopped after {progress.episodes} of {config.episodes} episodes")
    done = {"algo": job.algo, "world": job.world, "seed": job.seed, "episodes": progress.episodes,
            "env_steps": progress.env_steps, "wall_s": round(progress.wall_s, 1),
            "this_process_wall_s": round(time.monotonic() - started, 1),
            "this_process_cpu_s": round(time.process_time() - cpu, 1)}
    write_json_atomically(job.out / DONE, done)
    return done


def run_evaluation(job: EvalJob) -> dict:
    """Evaluate one model in one world (realistic sensor and actuation, jittered starts, greedy), keeping
    every trial so the report's numbers can be checked against them."""
    from agent.evaluate import DEFAULT_JITTER, Conditions, run_trials
    from agent.model_file import load_model
    from agent.networks import configure_torch_for_cpu
    from domain.stats import TableRow, TrialResult
    from domain.task import task_config
    from domain.world import load_world

    if job.done():
        return json.loads(job.out.read_text())
    configure_torch_for_cpu(1)
    cpu = time.process_time()
    model = load_model(job.model)
    world = load_world(job.world)
    task = task_config(model.metadata.get("task", "paper"))
    conditions = Conditions()
    played = run_trials(model, world, task, trials=job.trials_per_goal, seed=job.eval_seed, conditions=conditions,
                        jitter=DEFAULT_JITTER, warn_other_world=False)
    goals = world.evaluation_goals
    trials = []
    for t in played:
        gx, gy = goals[t.goal_index]
        trials.append({"goal_index": t.goal_index, "outcome": t.outcome, "steps": t.steps,
                       "episode_time": round(t.steps * task.dt, 3), "path_length": round(t.path_length, 4),
                       "shortest_path": round(math.hypot(gx - t.path[0][0], gy - t.path[0][1]), 4)})
    row = TableRow.from_trials(TrialResult(t["outcome"], t["episode_time"], t["path_length"], t["shortest_path"])
                               for t in trials)
    result = {"algo": job.algo, "trained_on": job.trained_on, "seed": job.seed, "world": world.name,
              "conditions": conditions.describe(), "jitter": [DEFAULT_JITTER[0], math.degrees(DEFAULT_JITTER[1])],
              "trials_per_goal": job.trials_per_goal, "eval_seed": job.eval_seed,
              "cpu_s": round(time.process_time() - cpu, 2), "row": row.to_dict(), "trials": trials}
    job.out.parent.mkdir(parents=True, exist_ok=True)
    write_json_atomically(job.out, result)
    return result
