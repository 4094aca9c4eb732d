"""The training loop: determinism, metrics, checkpoints, stop and resume, crash recovery."""

from __future__ import annotations

import csv

import numpy as np
import pytest
import torch

from agent.config import preset_config
from agent.exploration import EpsilonSchedule
from agent.metrics import read_metrics
from agent.model_file import load_model
from agent.networks import NetworkSpec
from agent.run_files import CHECKPOINT, METRICS, MODEL, VALUES
from agent.train import Trainer, train
from agent.value_log import discounted_returns, episode_values, read_values
from domain.task import Outcome
from sim.vec_env import BatchedNavEnv

torch.set_num_threads(1)


def tiny(episodes: int = 6, seed: int = 3, algo: str = "ddqn"):
    """A configuration small enough for a test: few copies, a small network, learning from the start."""
    config = preset_config("fast", algo=algo, world="stage1", episodes=episodes, seed=seed)
    return config.replace(n_envs=4, network=NetworkSpec(hidden=(32, 32)), learning_starts=64,
                          transitions_per_update=4, replay_size=5000, batch_size=32)


def _rows_without_time(path):
    with open(path, newline="") as f:
        return [{k: v for k, v in row.items() if k != "wall_s"} for row in csv.DictReader(f)]


def test_training_is_deterministic_for_a_seed(tmp_path):
    train(tiny(), tmp_path / "a", progress_bar=False)
    train(tiny(), tmp_path / "b", progress_bar=False)
    train(tiny(seed=4), tmp_path / "c", progress_bar=False)
    a, b, c = (_rows_without_time(tmp_path / d / METRICS) for d in "abc")
    assert len(a) == 6 and a == b
    assert a != c
    wa, wb = (load_model(tmp_path / d / MODEL).network.state_dict() for d in "ab")
    assert all(torch.equal(wa[k], wb[k]) for k in wa)


def test_linear_epsilon_is_a_function_of_the_env_steps_taken(tmp_path):
    """With ``linear_steps`` each episode's epsilon is the linear schedule at the env steps before its last
    step (all copies counted), down to the floor, whatever the number of episodes finished."""
    schedule = EpsilonSchedule(start=1.0, end=0.1, linear_steps=400)
    train(tiny(episodes=20).replace(epsilon=schedule), tmp_path, progress_bar=False)
    records = read_metrics(tmp_path / METRICS)
    assert records[-1].env_steps > 400, "the run goes past the schedule's end"
    for r in records:
        assert r.epsilon == pytest.approx(1.0 - 0.9 * min(1.0, (r.env_steps - 4) / 400), abs=1e-6)
    assert records[-1].epsilon == pytest.approx(0.1)


def test_anneal_steps_moves_the_learning_rate_by_env_steps(tmp_path):
    """With ``anneal_steps`` the rate at the last step is the linear anneal at the env steps before it, not at
    the fraction of episodes done (a 10**6-episode budget would leave it at lr)."""
    config = tiny(episodes=10**6).replace(anneal_steps=1000)
    trainer = Trainer(config, tmp_path)
    trainer.run(stop=lambda: trainer.progress.env_steps >= 800, progress_bar=False)
    lr, final = config.learner.lr, config.learner.lr_final
    expected = lr + (final - lr) * (trainer.progress.env_steps - 4) / 1000
    assert trainer.learner.optimizer.param_groups[0]["lr"] == pytest.approx(expected)
    assert expected < 0.5 * lr


def test_metrics_checkpoint_and_model_are_written(tmp_path):
    progress = train(tiny(), tmp_path, progress_bar=False)
    records = read_metrics(tmp_path / METRICS)
    assert [r.episode for r in records] == list(range(6)) and progress.episodes == 6
    assert {r.outcome for r in records} <= {"success", "collision", "timeout"}
    assert all(r.steps >= 1 and 0.0 < r.epsilon <= 1.0 for r in records)
    assert records[-1].env_steps == progress.env_steps
    assert any(r.loss == r.loss for r in records), "updates ran, so some episodes carry a loss"
    model = load_model(tmp_path / MODEL)
    meta = model.metadata
    assert meta["algorithm"] == "ddqn" and meta["world"] == "stage1" and meta["training"]["seed"] == 3
    assert meta["observation"]["size"] == 26 and meta["actions"]["angular_z"] == [-1.5, -0.75, 0.0, 0.75, 1.5]
    assert (tmp_path / CHECKPOINT).exists()


def test_stop_then_resume_loses_nothing(tmp_path):
    calls = {"n": 0}

    def stop_soon() -> bool:  # as Ctrl-C in the CLI: asked to stop part-way through
        calls["n"] += 1
        return calls["n"] > 80

    first = train(tiny(episodes=16), tmp_path, stop=stop_soon, progress_bar=False)
    assert 0 < first.episodes < 16
    assert len(read_metrics(tmp_path / METRICS)) == first.episodes, "every finished episode is on disk"
    with pytest.raises(ValueError, match="--resume"):
        train(tiny(episodes=16), tmp_path, progress_bar=False)
    final = train(tiny(episodes=16), tmp_path, resume=True, progress_bar=False)
    records = read_metrics(tmp_path / METRICS)
    assert final.episodes == 16 and [r.episode for r in records] == list(range(16))
    assert final.env_steps > first.env_steps and final.segment == 2


def test_resume_after_a_crash_replays_from_the_checkpoint(tmp_path):
    train(tiny(episodes=6), tmp_path, progress_bar=False)
    with open(tmp_path / METRICS, "a") as f:  # episodes finished after the last checkpoint, then a crash
        f.write("6,1,success,10,0.5,,1,1\n7,1,success,10,0.5,,1,1\n")
    train(tiny(episodes=9), tmp_path, resume=True, progress_bar=False)
    records = read_metrics(tmp_path / METRICS)
    assert [r.episode for r in records] == list(range(9))
    assert records[6].env_steps > records[5].env_steps  # the crashed run's rows were replaced, not kept


def test_resume_needs_a_checkpoint(tmp_path):
    with pytest.raises(FileNotFoundError, match="no checkpoint"):
        train(tiny(), tmp_path, resume=True, progress_bar=False)


def test_a_robot_that_arrived_drives_on_from_where_it_stands(tmp_path):
    trainer = Trainer(tiny(), tmp_path)
    env = BatchedNavEnv(trainer.world, n_envs=2, seed=1)
    next_obs = env.reset()
    spawn_obs = next_obs.copy()
    arrival = np.array([[0.7, -0.4, 1.0], [0.0, 0.0, 0.0]])
    info = {"outcome": np.array([Outcome.success.code, Outcome.collision.code], dtype=np.int8), "pose": arrival}
    trainer._continue_from_goals(env, next_obs, info)
    np.testing.assert_allclose(env.poses[0], arrival[0])
    goal = env.goals[0]
    assert np.hypot(*(goal - arrival[0, :2])) >= 0.5 and next_obs[0, -1] == pytest.approx(np.hypot(*(goal - arrival[0, :2])))
    np.testing.assert_array_equal(next_obs[1], spawn_obs[1])  # a collision restarts at the spawn as usual


def test_value_log_sets_max_q_beside_the_return_obtained(tmp_path):
    """values.csv: one row per counted episode, each episode's mean max-Q from the acting forward pass beside
    the mean discounted return, and it resumes like episodes.csv."""
    calls = {"n": 0}

    def stop_soon() -> bool:
        calls["n"] += 1
        return calls["n"] > 80

    first = train(tiny(episodes=12), tmp_path, stop=stop_soon, progress_bar=False)
    assert [r.episode for r in read_values(tmp_path / VALUES)] == list(range(first.episodes))
    train(tiny(episodes=12), tmp_path, resume=True, progress_bar=False)
    values, episodes = read_values(tmp_path / VALUES), read_metrics(tmp_path / METRICS)
    assert [v.episode for v in values] == list(range(12))
    assert [(v.outcome, v.env_steps) for v in values] == [(e.outcome, e.env_steps) for e in episodes]
    for v, e in zip(values, episodes):
        if e.steps == 1:  # a one-step episode's discounted return is its return
            assert v.return_mean == pytest.approx(e.ret, rel=1e-5)
        assert abs(v.return_mean) <= max(abs(e.ret), 200.0) + 1e-6
    assert len({round(v.q_max_mean, 6) for v in values}) > 1, "the network's values were read, not a constant"


def test_discounted_returns_and_episode_values():
    assert discounted_returns(np.array([1.0, 0.0, 2.0]), 0.5) == pytest.approx([1.5, 1.0, 2.0])
    q_mean, g_mean = episode_values([1.0, 3.0], [0.0, 200.0], 0.99)
    assert q_mean == 2.0 and g_mean == pytest.approx((0.99 * 200 + 200) / 2)
