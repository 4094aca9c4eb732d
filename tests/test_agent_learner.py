"""Q-networks, replay, TD targets (DQN vs DDQN), truncation handling and exploration."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from torch import nn

from agent.exploration import EpsilonSchedule, epsilon_greedy
from agent.learner import Learner, LearnerConfig, next_state_value, td_target
from agent.networks import PAPER_NETWORK, RELEASED_NETWORK, NetworkSpec, build_q_network
from agent.replay import ReplayBuffer
from agent.train import replay_rows
from domain.task import TaskConfig
from sim.vec_env import BatchedNavEnv

torch.set_num_threads(1)  # small matrices: extra threads only spin, badly so on a shared 2-core machine


def test_paper_and_released_networks_have_the_documented_shapes():
    paper = build_q_network(PAPER_NETWORK)
    linears = [m for m in paper if isinstance(m, nn.Linear)]
    assert [(m.in_features, m.out_features) for m in linears] == [(26, 256), (256, 256), (256, 256), (256, 5)]
    assert not any(isinstance(m, nn.Dropout) for m in paper)
    released = build_q_network(RELEASED_NETWORK)
    assert [type(m) for m in released] == [nn.Linear, nn.ReLU, nn.Linear, nn.ReLU, nn.Dropout, nn.Linear]
    assert released[4].p == 0.2
    with pytest.raises(ValueError):
        NetworkSpec(hidden=())


def _fixed_q(values: list[float]) -> nn.Module:
    """A 'network' returning the same Q-values for every input."""
    layer = nn.Linear(1, len(values))
    with torch.no_grad():
        layer.weight.zero_()
        layer.bias.copy_(torch.tensor(values))
    return layer


def test_dqn_and_ddqn_differ_only_in_who_selects_the_next_action():
    online = _fixed_q([0.0, 0.0, 9.0])   # online net prefers action 2
    target = _fixed_q([1.0, 5.0, 3.0])   # target net prefers action 1
    s = torch.zeros(4, 1)
    assert next_state_value(online, target, s, double=False).tolist() == [5.0] * 4  # max of target
    assert next_state_value(online, target, s, double=True).tolist() == [3.0] * 4   # target at online's argmax


def test_td_target_bootstraps_unless_terminal():
    reward = torch.tensor([0.0, 200.0, -20.0, 0.0])
    terminal = torch.tensor([0.0, 1.0, 1.0, 0.0])
    next_value = torch.tensor([10.0, 10.0, 10.0, -4.0])
    assert td_target(reward, terminal, next_value, 0.99).tolist() == pytest.approx([9.9, 200.0, -20.0, -3.96])


def test_time_limit_truncation_is_stored_as_non_terminal_with_its_own_last_state():
    task = TaskConfig(max_steps=3)
    env = BatchedNavEnv("stage1", n_envs=2, task=task, seed=5)
    obs = env.reset()
    straight = np.full(2, 2)
    for _ in range(3):
        prev = obs
        obs, reward, terminated, truncated, info = env.step(straight)
    assert truncated.all() and not terminated.any()
    rows = replay_rows(prev, straight, reward, obs, terminated, truncated, info)
    stored_obs, _, _, stored_next, terminal = rows
    assert (terminal == 0).all(), "a timeout must bootstrap"
    np.testing.assert_array_equal(stored_next, info["final_obs"])  # not the auto-reset first observation
    assert not np.array_equal(stored_next, obs)
    np.testing.assert_array_equal(stored_obs, prev)


def test_replay_ring_overwrites_oldest_and_round_trips(tmp_path):
    buf = ReplayBuffer(5, obs_size=2, seed=0)
    for start in (0, 3, 6):
        idx = np.arange(start, start + 3)
        buf.add(np.stack([idx, idx], 1).astype(np.float32), idx, idx.astype(np.float32),
                np.zeros((3, 2), np.float32), np.zeros(3, np.float32))
    assert len(buf) == 5 and buf.cursor == 4
    assert sorted(buf.action.tolist()) == [4, 5, 6, 7, 8]  # 0..3 overwritten
    buf.save(tmp_path / "r.npz")
    other = ReplayBuffer(5, obs_size=2, seed=123)
    other.load(tmp_path / "r.npz")
    a, b = buf.sample(16), other.sample(16)  # the sampler's RNG state travels too
    assert torch.equal(a.action, b.action) and torch.equal(a.obs, b.obs)
    assert set(a.action.tolist()) <= {4, 5, 6, 7, 8}
    with pytest.raises(ValueError, match="does not match"):
        ReplayBuffer(6, obs_size=2).load(tmp_path / "r.npz")


def test_learner_fits_a_one_step_problem_and_hard_copies_the_target():
    spec = NetworkSpec(obs_size=2, n_actions=2, hidden=(32,))
    learner = Learner(spec, LearnerConfig(lr=1e-2, target_update=10), double=True, seed=0)
    buf = ReplayBuffer(256, obs_size=2, seed=0)
    obs = np.random.default_rng(0).normal(size=(256, 2)).astype(np.float32)
    actions = np.arange(256) % 2
    buf.add(obs, actions, np.where(actions == 1, 1.0, -1.0).astype(np.float32), obs, np.ones(256, np.float32))
    before = [p.clone() for p in learner.target.parameters()]
    for _ in range(9):
        learner.update(buf.sample(64))
    assert all(torch.equal(a, b) for a, b in zip(before, learner.target.parameters())), "target moved early"
    for _ in range(291):
        learner.update(buf.sample(64))
    q = learner.online(torch.from_numpy(obs))
    assert (q[:, 1] > 0.8).all() and (q[:, 0] < -0.8).all()
    assert learner.greedy_actions(torch.from_numpy(obs)).eq(1).all()
    for a, b in zip(learner.online.parameters(), learner.target.parameters()):
        assert torch.equal(a, b)  # 300 updates: copied at update 300


def test_linear_epsilon_follows_env_steps_not_episodes():
    """SB3's DQN schedule: linear from start to end over linear_steps transitions, then flat at end."""
    sched = EpsilonSchedule(start=1.0, end=0.05, linear_steps=100_000)
    assert sched(0, 0) == 1.0 and sched(10**6, 0) == 1.0  # episodes do not move it
    assert sched(0, 50_000) == pytest.approx(0.525) and sched(0, 25_000) == pytest.approx(0.7625)
    assert sched(0, 100_000) == pytest.approx(0.05) and sched(0, 10**7) == pytest.approx(0.05)
    with pytest.raises(ValueError):
        EpsilonSchedule(linear_steps=0)


def test_epsilon_schedule_and_greedy_choice():
    sched = EpsilonSchedule(start=1.0, end=0.05, decay=0.99)
    assert sched(0, 0) == 1.0 and sched(1, 10**6) == pytest.approx(0.99) and sched(10_000, 0) == 0.05
    with pytest.raises(ValueError):
        EpsilonSchedule(start=0.1, end=0.5)
    greedy = np.full(10_000, 3)
    assert (epsilon_greedy(greedy, 0.0, 5, np.random.default_rng(0)) == 3).all()
    mixed = epsilon_greedy(greedy, 0.5, 5, np.random.default_rng(0))
    assert 0.55 < (mixed == 3).mean() < 0.65  # 0.5 greedy + 0.5 * 1/5 random hits
    assert np.array_equal(mixed, epsilon_greedy(greedy, 0.5, 5, np.random.default_rng(0)))
