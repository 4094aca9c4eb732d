"""The compiled kernels (sim.step_kernel) against the numpy code they mirror: the same results, bit for bit."""

from __future__ import annotations

import numpy as np
import pytest

from domain.task import Outcome, TaskConfig
from domain.world import load_world
from sim import step_kernel
from sim.kinematics import Realism
from sim.lidar import LidarModel
from sim.vec_env import BatchedNavEnv, Randomisation

STRAIGHT = 2  # action: w = 0

CONFIGS = {
    "paper": {},
    "evaluation starts, stage3": {"world": "stage3", "eval_mode": True},
    "drive realism": {"realism": Realism(wheel_saturation=True, acceleration_limit=True, motor_noise=True)},
    "released task, random starts, stage4": {"world": "stage4", "task": TaskConfig.released(), "random_starts": True},
    "noiseless lidar": {"lidar": LidarModel(noise_sigma=0.0)},
    "short episodes": {"task": TaskConfig(max_steps=25)},
}


def outputs(env: BatchedNavEnv, actions: np.ndarray) -> list[np.ndarray]:
    out = [env.reset()]
    for a in actions:
        obs, reward, terminated, truncated, info = env.step(a)
        out += [obs, reward, terminated, truncated, info["final_obs"], info["outcome"], info["pose"]]
    return out + [env.poses, env.goals, env.episode_steps]


@pytest.mark.parametrize("name", CONFIGS)
@pytest.mark.parametrize("n", [1, 5])
def test_compiled_step_equals_numpy_step(name, n):
    options = {"world": "stage2", **CONFIGS[name]}
    actions = np.random.default_rng(n).integers(0, 5, (600, n))
    fast = BatchedNavEnv(n_envs=n, seed=7, **options)
    assert fast._compiled is not None  # the kernel is what this test runs
    want = outputs(BatchedNavEnv(n_envs=n, seed=7, compiled=False, **options), actions)
    have = outputs(fast, actions)
    assert len(have) == len(want)
    for a, b in zip(want, have):
        assert a.dtype == b.dtype
        np.testing.assert_array_equal(a, b)
    ended = set(np.concatenate(have[6:-3:7]).tolist())
    assert Outcome.collision.code in ended  # episodes ended and restarted
    assert Outcome.timeout.code in ended or name != "short episodes"


@pytest.mark.parametrize("world, pose", [
    ("stage2", (0.6, 0.6, 0.0)),  # inside a cylinder: every beam blocked at the emitter
    ("stage1", (1.84, 0.0, 0.0)),  # driving out of the arena into the wall (every edge, inside a box)
    ("stage4", (0.204, 0.3, 1.0)),  # inside an inner wall
])
def test_compiled_step_equals_numpy_step_inside_obstacles(world, pose):
    results = []
    for compiled in (True, False):
        env = BatchedNavEnv(world, n_envs=2, seed=3, compiled=compiled)
        env.reset()
        env.reset_to(1, pose, (0.0, 0.0))
        results.append(env.step(np.array([STRAIGHT, STRAIGHT])))
    (obs, reward, terminated, truncated, info), numpy_step = results
    for a, b in zip((obs, reward, terminated, truncated, *info.values()), (*numpy_step[:4], *numpy_step[4].values())):
        np.testing.assert_array_equal(a, b)
    assert info["outcome"][1] == Outcome.collision.code and reward[1] == -20


@pytest.mark.parametrize("options", [
    {"lidar": LidarModel.realistic()},
    {"realism": Realism(latency=0.05)},
    {"randomisation": Randomisation()},
    {"observation": "sector_min"},
])
def test_other_models_step_in_numpy(options):
    assert BatchedNavEnv("stage2", 2, **options)._compiled is None


@pytest.mark.parametrize("world", ["stage1", "stage2", "stage3", "stage4"])
def test_compiled_cast_equals_obstacles_cast(world):
    world = load_world(world)
    b, rng = world.bounds, np.random.default_rng(0)
    # inside the arena, in obstacles and out past the walls (where every edge counts), at any heading
    origins = rng.uniform([b.xmin - 0.5, b.ymin - 0.5], [b.xmax + 0.5, b.ymax + 0.5], (400, 2))
    yaws = rng.uniform(-np.pi, np.pi, 400)
    offsets = np.radians(np.arange(0, 360, 0.5))
    want = world.obstacles.cast(origins, yaws, offsets)
    have = step_kernel.cast(world.obstacles, origins, yaws, offsets)
    assert have.dtype == np.float32 and have.shape == (400, 720)
    np.testing.assert_array_equal(want, have)
    clear = world.obstacles.clearance(origins)
    assert (clear < 0).any() and (have[clear < 0] == 0).all()  # origins in an obstacle: blocked
    assert np.isinf(have).any()  # beams out of the arena's far side hit nothing
