"""The training loop: N env copies act in one batched forward pass, transitions go to replay, and the
learner makes one gradient update per ``transitions_per_update`` transitions collected.

A run directory holds ``config.json``, ``episodes.csv`` (flushed per episode), ``values.csv`` (mean max-Q
beside the discounted return obtained, per episode: :mod:`agent.value_log`), ``checkpoint.pt`` +
``replay.npz`` (everything needed to resume), ``model.pt`` (the latest policy as a model file) and
``training_curve.png``. Checkpoints are written every ``checkpoint_every_s`` seconds, at the end, and when
``stop()`` turns true (Ctrl-C / SIGTERM in the CLI), always atomically. A run is deterministic for its seed;
a resumed run continues deterministically from its checkpoint (the interrupted episodes start afresh).
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from pydantic import ValidationError

from agent.config import TrainConfig
from agent.exploration import epsilon_greedy
from agent.learner import Learner
from agent.metrics import EpisodeRecord, MetricsLog, RollingSuccess
from agent.model_file import action_spec, observation_spec, save_model
from agent.networks import configure_torch_for_cpu
from agent.replay import ReplayBuffer
from agent.run_files import CHECKPOINT, CONFIG, METRICS, MODEL, REPLAY, SNAPSHOTS, VALUES
from agent.value_log import ValueRecord, ValuesLog, episode_values
from domain import __version__
from domain.atomic_file import replace_atomically
from domain.config import error_line
from domain.task import Outcome, TaskConfig, task_config
from domain.world import load_world
from sim.goals import GoalSampler
from sim.vec_env import BatchedNavEnv


def env_seed(seed: int, segment: int) -> int:
    """Seed of the env for one uninterrupted stretch of a run; copies use seed .. seed + N - 1, so runs and
    resumed stretches are spaced apart and never replay each other's episodes."""
    return seed * 100_000 + segment * 1_000


def replay_rows(obs, actions, reward, next_obs, terminated, truncated, info):
    """Transitions of one batched step as stored in replay: where an episode ended, the next state is its
    last observation (``next_obs`` already belongs to the next episode), and only a goal or a collision is
    terminal; a time-limit truncation bootstraps like any other step."""
    ended = terminated | truncated
    stored_next = np.where(ended[:, None], info["final_obs"], next_obs) if ended.any() else next_obs
    return obs, actions, reward, stored_next, terminated.astype(np.float32)


@dataclass
class Progress:
    """Counters that a checkpoint carries across a resume."""

    episodes: int = 0
    env_steps: int = 0
    wall_s: float = 0.0
    segment: int = 0


class Trainer:
    def __init__(self, config: TrainConfig, out: Path) -> None:
        self.config, self.out = config, Path(out)
        self.world = None if config.generated else load_world(config.world)
        self.task = task_config(config.task)
        self.learner = Learner(config.network, config.learner, double=config.double, seed=config.seed)
        self.replay = ReplayBuffer(config.replay_size, config.network.obs_size, seed=config.seed)
        self.rng = np.random.default_rng(config.seed)
        self.progress = Progress()
        self.success = RollingSuccess()

    # --- persistence ----------------------------------------------------------------------------------
    def save_checkpoint(self) -> None:
        state = {"learner": self.learner.state_dict(), "progress": vars(self.progress),
                 "rng": json.dumps(self.rng.bit_generator.state), "torch_rng": torch.get_rng_state(),
                 "success": self.success.history()}
        replace_atomically(self.out / REPLAY, self.replay.save)
        replace_atomically(self.out / CHECKPOINT, lambda tmp: torch.save(state, tmp))
        save_model(self.out / MODEL, self.learner.online, self.model_metadata())

    def load_checkpoint(self) -> None:
        state = torch.load(self.out / CHECKPOINT, weights_only=True)
        self.learner.load_state_dict(state["learner"])
        self.progress = Progress(**state["progress"])
        self.rng.bit_generator.state = json.loads(state["rng"])
        torch.set_rng_state(state["torch_rng"])
        self.success = RollingSuccess(history=state["success"])
        self.replay.load(self.out / REPLAY)

    def model_metadata(self) -> dict:
        c = self.config
        return {"algorithm": c.algo, "world": c.world if c.generated else self.world.name, "sensors": c.sensors,
                "observation": observation_spec(c.observation),
                "actions": action_spec(self.task), "network": c.network.to_dict(), "task": c.task,
                "training": {"command": c.command, "seed": c.seed, "preset": c.preset,
                             "episodes": self.progress.episodes, "env_steps": self.progress.env_steps,
                             "wall_s": round(self.progress.wall_s, 1)},
                "arena_version": __version__}

    # --- the loop -------------------------------------------------------------------------------------
    def run(self, stop: Callable[[], bool] = lambda: False, progress_bar: bool = True) -> Progress:
        c, p = self.config, self.progress
        metrics = MetricsLog(self.out / METRICS, keep=p.episodes)
        values = ValuesLog(self.out / VALUES, keep=p.episodes)
        env = make_env(c, self.world, self.task, env_seed(c.seed, p.segment))
        bar = _bar(c.episodes, p.episodes, progress_bar)
        running = _RunningEpisodes(c.n_envs)
        obs = env.reset()
        started, last_ckpt, wall0 = time.monotonic(), time.monotonic(), p.wall_s
        steps_at_start, updates_due = p.env_steps, 0.0
        try:
            while p.episodes < c.episodes and not stop():
                epsilon = c.epsilon(p.episodes, p.env_steps)
                self.learner.anneal(p.env_steps / c.anneal_steps if c.anneal_steps else p.episodes / c.episodes)
                greedy, q_max = (t.numpy() for t in self.learner.greedy_with_values(torch.from_numpy(obs)))
                actions = epsilon_greedy(greedy, epsilon, c.network.n_actions, self.rng)
                next_obs, reward, terminated, truncated, info = env.step(actions)
                self.replay.add(*replay_rows(obs, actions, reward, next_obs, terminated, truncated, info))
                if c.continue_after_goal:
                    self._continue_from_goals(env, next_obs, info)
                obs = next_obs
                p.env_steps += c.n_envs
                losses, updates_due = self._learn(updates_due)
                running.step(reward, losses, q_max)

                for i in np.flatnonzero(terminated | truncated):
                    ret, steps, loss, (q_seen, rewards) = running.finish(i)
                    if not info["outcome"][i] or p.episodes >= c.episodes:
                        continue  # interrupted by an arena change (generated worlds), or past the budget
                    outcome = Outcome.of_code(info["outcome"][i])
                    p.wall_s = wall0 + time.monotonic() - started
                    metrics.write(EpisodeRecord(p.episodes, ret, outcome, steps, epsilon, loss, p.env_steps,
                                                round(p.wall_s, 2)))
                    values.write(ValueRecord(p.episodes, p.env_steps, outcome,
                                             *episode_values(q_seen, rewards, c.learner.gamma)))
                    self.success.add(outcome)
                    p.episodes += 1
                    if c.snapshot_every and p.episodes % c.snapshot_every == 0:
                        self._snapshot()
                    bar.update(1)
                    rate = (p.env_steps - steps_at_start) / max(time.monotonic() - started, 1e-9)
                    bar.set_postfix_str(f"success {self.success.rate:.0%} eps {epsilon:.3f} {rate:,.0f} steps/s")
                if time.monotonic() - last_ckpt >= c.checkpoint_every_s:
                    self._checkpoint(metrics, wall0, started)
                    last_ckpt = time.monotonic()
        finally:  # a stop, the end, or an exception: the state on disk always matches episodes.csv
            p.segment += 1
            values.flush()
            self._checkpoint(metrics, wall0, started)
            metrics.close()
            values.close()
            bar.close()
        return p

    def _snapshot(self) -> None:
        folder = self.out / SNAPSHOTS
        folder.mkdir(exist_ok=True)
        save_model(folder / f"model_{self.progress.episodes:06d}.pt", self.learner.online, self.model_metadata())

    def _continue_from_goals(self, env, next_obs: np.ndarray, info: dict) -> None:
        """Copies that reached their goal start the next episode where they stand, with a new goal."""
        for i in np.flatnonzero(info["outcome"] == Outcome.success.code):
            pose = info["pose"][i]
            goal = next(GoalSampler(self.world, start=pose[:2]).stream(self.rng))
            next_obs[i] = env.reset_to(i, pose, goal)

    def _learn(self, updates_due: float) -> tuple[list[float], float]:
        """The gradient updates owed for the transitions just stored (one per ``transitions_per_update``)."""
        c = self.config
        if len(self.replay) < c.learning_starts:
            return [], updates_due
        updates_due += c.n_envs / c.transitions_per_update
        losses = []
        while updates_due >= 1.0:
            losses.append(self.learner.update(self.replay.sample(c.batch_size)))
            updates_due -= 1.0
        return losses, updates_due

    def _checkpoint(self, metrics: MetricsLog, wall0: float, started: float) -> None:
        self.progress.wall_s = wall0 + time.monotonic() - started
        metrics.flush()
        self.save_checkpoint()


def make_env(config: TrainConfig, world, task: TaskConfig, seed: int):
    """The training env a config asks for: one world, or rotating generated arenas; ideal or realistic
    sensor and actuation models."""
    from agent.evaluate import Conditions
    from sim.arena_rotation import RotatingArenas
    from sim.vec_env import Randomisation

    lidar, realism = Conditions(ideal=config.sensors == "ideal").models()
    randomisation = Randomisation() if config.randomise else None
    if config.generated:
        return RotatingArenas(config.n_envs, task, seed, lidar=lidar, realism=realism, randomisation=randomisation,
                              observation=config.observation)
    return BatchedNavEnv(world, n_envs=config.n_envs, task=task, seed=seed, lidar=lidar, realism=realism,
                         randomisation=randomisation, observation=config.observation)


class _RunningEpisodes:
    """Return, length and TD loss of the episode each env copy is playing, and per step the max-Q of the state
    and the reward (for :mod:`agent.value_log`)."""

    def __init__(self, n: int) -> None:
        self.ret, self.steps = np.zeros(n), np.zeros(n, dtype=np.int64)
        self.loss_sum, self.loss_count = np.zeros(n), np.zeros(n, dtype=np.int64)
        self.q_max: list[list[float]] = [[] for _ in range(n)]
        self.rewards: list[list[float]] = [[] for _ in range(n)]

    def step(self, reward: np.ndarray, losses: list[float], q_max: np.ndarray) -> None:
        self.ret += reward
        self.steps += 1
        self.loss_sum += sum(losses)
        self.loss_count += len(losses)
        for seen, value in zip(self.q_max, q_max.tolist()):
            seen.append(value)
        for got, value in zip(self.rewards, reward.tolist()):
            got.append(value)

    def finish(self, i: int) -> tuple[float, int, float, tuple[list[float], list[float]]]:
        """(return, steps, mean loss or NaN, (max-Q per state, reward per step)) of copy ``i``'s episode,
        which then starts afresh."""
        out = (float(self.ret[i]), int(self.steps[i]),
               float(self.loss_sum[i] / self.loss_count[i]) if self.loss_count[i] else float("nan"),
               (self.q_max[i], self.rewards[i]))
        self.ret[i] = self.steps[i] = self.loss_sum[i] = self.loss_count[i] = 0
        self.q_max[i], self.rewards[i] = [], []
        return out


def _bar(total: int, initial: int, enabled: bool):
    from tqdm import tqdm

    return tqdm(total=total, initial=initial, unit="ep", desc="train", disable=not enabled, dynamic_ncols=True)


def train(config: TrainConfig, out: Path, *, resume: bool = False, stop: Callable[[], bool] = lambda: False,
          progress_bar: bool = True, threads: int | None = 1) -> Progress:
    """Train (or resume) a run in ``out``; returns its progress counters."""
    configure_torch_for_cpu(threads)
    out = Path(out)
    if resume:
        if not (out / CHECKPOINT).exists():
            raise FileNotFoundError(f"{out}: no checkpoint to resume ({CHECKPOINT} missing)")
    elif (out / CHECKPOINT).exists():
        raise ValueError(f"{out}: already holds a training run; pass --resume to continue it or choose another --out")
    out.mkdir(parents=True, exist_ok=True)
    (out / CONFIG).write_text(config.to_json() + "\n")
    trainer = Trainer(config, out)
    if resume:
        trainer.load_checkpoint()
    return trainer.run(stop=stop, progress_bar=progress_bar)


def load_run_config(out: Path) -> TrainConfig:
    path = Path(out) / CONFIG
    if not path.exists():
        raise FileNotFoundError(f"{out}: not a training run ({CONFIG} missing)")
    try:
        return TrainConfig.from_dict(json.loads(path.read_text()))
    except ValidationError as exc:
        raise ValueError(f"{path}: {error_line(exc)}") from None
