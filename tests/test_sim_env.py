"""Task rules, the batched env and the Gymnasium env."""

from __future__ import annotations

import math
import warnings

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import sim
from domain.task import RUNNING, Outcome, TaskConfig
from sim.goals import MIN_GOAL_DISTANCE
from sim.kinematics import Realism
from sim.lidar import LidarModel, scan
from sim.vec_env import BatchedNavEnv

STRAIGHT, LEFT_FAST = 2, 4  # actions: w = 0 and w = +1.5 rad/s
QUIET = LidarModel(noise_sigma=0.0)


def test_presets():
    paper, released = TaskConfig.paper(), TaskConfig.released()
    assert (paper.goal_radius, paper.collision_distance, paper.max_steps) == (0.25, 0.12, 500)
    assert (paper.reward_goal, paper.reward_collision, paper.linear_speed, paper.dt) == (200, -20, 0.15, 0.2)
    assert paper.actions == (-1.5, -0.75, 0.0, 0.75, 1.5) and paper.n_actions == 5
    assert (released.goal_radius, released.collision_distance) == (0.35, 0.18)
    with pytest.raises(ValueError, match="max_steps"):
        TaskConfig(max_steps=0)


def test_observation_layout_and_first_ranges():
    env = BatchedNavEnv("stage2", 1, lidar=QUIET)
    env.reset()
    obs = env.reset_to(0, (0.2, -0.3, 0.5), (1.2, 0.7))
    assert obs.shape == (26,) and obs.dtype == np.float32
    np.testing.assert_allclose(obs[:24], scan(env.world, np.array([0.2, -0.3, 0.5]))[::15], atol=1e-6)
    assert obs[24] == pytest.approx(math.atan2(1.0, 1.0) - 0.5, abs=1e-6)
    assert obs[25] == pytest.approx(math.sqrt(2), abs=1e-6)


def test_goal_reached_gives_reward_and_terminates():
    env = BatchedNavEnv("stage1", 1, lidar=QUIET)
    env.reset()
    env.reset_to(0, (0.0, 0.0, 0.0), (0.26, 0.0))  # 0.03 m per step: 0.23 m away after one step
    obs, reward, terminated, truncated, info = env.step(np.array([STRAIGHT]))
    assert reward[0] == 200 and terminated[0] and not truncated[0]
    assert info["outcome"][0] == Outcome.success.code
    np.testing.assert_allclose(info["pose"][0], [0.03, 0.0, 0.0], atol=1e-12)
    assert info["final_obs"][0, 25] == pytest.approx(0.23, abs=1e-6)
    # Auto-reset: the returned obs is the next episode's first, from the spawn.
    assert env.episode_steps[0] == 0 and np.allclose(env.poses[0], [0, 0, 0])
    assert obs[0, 25] == pytest.approx(np.hypot(*env.goals[0]), abs=1e-6)


@pytest.mark.parametrize("task, gap, collides", [
    (TaskConfig.paper(), 0.145, True),  # 0.115 m after the step: below 0.12
    (TaskConfig.paper(), 0.16, False),
    (TaskConfig.released(), 0.20, True),  # 0.17 m: below the released 0.18
])
def test_collision_distance(task, gap, collides):
    env = BatchedNavEnv("stage1", 1, task=task, lidar=QUIET)
    env.reset()
    env.reset_to(0, (1.85 - gap, 0.0, 0.0), (-1.5, 1.5))  # facing the +x wall
    _, reward, terminated, truncated, info = env.step(np.array([STRAIGHT]))
    assert bool(terminated[0]) is collides and not truncated[0]
    assert reward[0] == (-20 if collides else 0)
    assert info["outcome"][0] == (Outcome.collision.code if collides else RUNNING)


def test_a_noisy_short_reading_is_a_collision():
    env = BatchedNavEnv("stage1", 1, lidar=LidarModel(noise_sigma=1.0), seed=3)
    env.reset()
    env.reset_to(0, (1.85 - 0.4, 0.0, 0.0), (-1.5, 1.5))  # clear by far, but sigma 1 m reads short
    outcomes = [env.step(np.array([LEFT_FAST]))[4]["outcome"][0] for _ in range(5)]
    assert Outcome.collision.code in outcomes


def test_step_500_truncates_not_terminates():
    env = BatchedNavEnv("stage1", 1)
    env.reset()
    env.reset_to(0, (0.0, 0.0, 0.0), (1.5, 1.5))  # circling with radius 0.1 m, never arrives
    for _ in range(499):
        _, reward, terminated, truncated, _ = env.step(np.array([LEFT_FAST]))
        assert not terminated[0] and not truncated[0] and reward[0] == 0
    _, reward, terminated, truncated, info = env.step(np.array([LEFT_FAST]))
    assert truncated[0] and not terminated[0] and reward[0] == 0 and info["outcome"][0] == Outcome.timeout.code


def run(env, actions):
    out = [env.reset()]
    for a in actions:
        obs, reward, terminated, truncated, info = env.step(a)
        out += [obs, reward, terminated, truncated, info["final_obs"], info["outcome"], info["pose"]]
    return out


@pytest.mark.parametrize("options", [
    {},
    {"eval_mode": True, "world": "stage3"},
    {"realism": Realism(wheel_saturation=True, acceleration_limit=True, motor_noise=True)},
])
def test_batched_equals_single_copies_for_the_same_seeds(options):
    options = {"world": "stage2", **options}
    n, steps = 4, 300
    actions = np.random.default_rng(0).integers(0, 5, (steps, n))
    batched = run(BatchedNavEnv(n_envs=n, seed=10, **options), actions)
    singles = [run(BatchedNavEnv(n_envs=1, seed=10 + i, **options), actions[:, i : i + 1]) for i in range(n)]
    for k, value in enumerate(batched):
        np.testing.assert_array_equal(value, np.concatenate([s[k] for s in singles]))
    ended = np.concatenate(batched[6::7])  # outcomes: episodes did end and restart along the way
    assert (ended == Outcome.collision.code).any()


def test_same_seed_same_run_other_seed_other_goals():
    actions = np.random.default_rng(1).integers(0, 5, (50, 8))
    a, b = run(BatchedNavEnv("stage2", 8, seed=4), actions), run(BatchedNavEnv("stage2", 8, seed=4), actions)
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x, y)
    assert not np.array_equal(BatchedNavEnv("stage2", 8, seed=5).reset(), a[0])


@pytest.mark.parametrize("name", ["stage2", "stage3"])
def test_training_goals_follow_the_rules(name):
    env = BatchedNavEnv(name, 200, seed=0)
    env.reset()
    goals, world = env.goals, env.world
    region = world.training_goals
    assert np.all(world.obstacles.clearance(goals) >= region.clearance)
    assert np.all(np.hypot(goals[:, 0] - world.spawn.x, goals[:, 1] - world.spawn.y) >= MIN_GOAL_DISTANCE)
    assert np.all((goals >= [region.xmin, region.ymin]) & (goals <= [region.xmax, region.ymax]))
    assert len(np.unique(goals, axis=0)) == 200
    assert np.all(env.poses == [world.spawn.x, world.spawn.y, world.spawn.yaw])


def test_evaluation_jitter_and_goals():
    env = BatchedNavEnv("stage2", 400, seed=0, eval_mode=True, jitter=(0.05, 0.1))
    env.reset()
    offsets = env.poses - [env.world.spawn.x, env.world.spawn.y, env.world.spawn.yaw]
    assert np.abs(offsets[:, :2]).max() <= 0.05 and np.abs(offsets[:, 2]).max() <= 0.1
    assert np.abs(offsets[:, :2]).max() > 0.04 and np.abs(offsets[:, 2]).max() > 0.08
    goals = env.world.evaluation_goals
    assert {tuple(g) for g in env.goals} == {tuple(g) for g in goals}
    np.testing.assert_array_equal(env.goals[:4], goals)  # seed 0: copy i starts at goal i


def test_pinned_goals_survive_auto_reset():
    env = BatchedNavEnv("stage2", 2, seed=0)
    goals = np.array([[1.5, 1.5], [-1.5, -1.5]])
    env.set_goals(goals)
    env.reset()
    np.testing.assert_array_equal(env.goals, goals)
    env.reset_to(0, (1.6, 0.0, 0.0), (1.5, 1.5))  # collides at once
    env.step(np.array([STRAIGHT, STRAIGHT]))
    np.testing.assert_array_equal(env.goals, goals)
    env.set_goals(None)
    env.reset()
    assert not np.array_equal(env.goals, goals)


def test_bad_input_is_rejected():
    env = BatchedNavEnv("stage2", 2)
    env.reset()
    for bad in (np.array([0, 5]), np.array([0.0, 1.0]), np.array([1, 2, 3]), np.array([-1, 0])):
        with pytest.raises(ValueError, match="actions"):
            env.step(bad)
    with pytest.raises(ValueError, match="outside the bounds"):
        env.set_goals([[0, 0], [9, 9]])
    with pytest.raises(ValueError, match="finite"):
        env.reset_to(0, (0, 0, math.nan), (1, 1))
    with pytest.raises(IndexError):
        env.reset_to(2, (0, 0, 0), (1, 1))
    with pytest.raises(ValueError, match="n_envs"):
        BatchedNavEnv("stage2", 0)


# ----- Gymnasium


def test_registered_env_passes_the_checker():
    env = gymnasium.make(sim.ENV_ID, world="stage2")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped)
    assert not [w for w in caught if "gymnasium" in str(w.filename)], [str(w.message) for w in caught]
    assert env.action_space == gymnasium.spaces.Discrete(5) and env.observation_space.shape == (26,)


def test_gym_env_is_copy_i_of_a_batched_env():
    seed, i, steps = 20, 2, 250
    actions = np.random.default_rng(2).integers(0, 5, (steps, 3))
    batched = BatchedNavEnv("stage2", 3, seed=seed - i)
    expected = [batched.reset()[i]]
    env = gymnasium.make(sim.ENV_ID, world="stage2").unwrapped
    got = [env.reset(seed=seed)[0]]
    for a in actions:
        obs, reward, terminated, truncated, info = batched.step(a)
        step = env.step(int(a[i]))
        expected.append((info["final_obs"][i], reward[i], terminated[i], truncated[i]))
        got.append(step[:4])
        if step[2] or step[3]:
            expected.append(obs[i])
            got.append(env.reset()[0])
    assert len(got) > steps + 1  # at least one episode ended
    for want, have in zip(expected, got):
        if isinstance(want, tuple):
            np.testing.assert_array_equal(want[0], have[0])
            assert (float(want[1]), bool(want[2]), bool(want[3])) == have[1:]
        else:
            np.testing.assert_array_equal(want, have)


def test_gym_reset_options_place_the_robot():
    env = gymnasium.make(sim.ENV_ID, world="stage1").unwrapped
    obs, info = env.reset(seed=0, options={"pose": (0.5, 0.5, 0.0), "goal": (1.5, 0.5)})
    assert obs[25] == pytest.approx(1.0) and obs[24] == pytest.approx(0.0, abs=1e-6)
    np.testing.assert_allclose(info["pose"], [0.5, 0.5, 0.0])
    with pytest.raises(ValueError, match="pose"):
        env.reset(options={"goal": (1, 1)})
