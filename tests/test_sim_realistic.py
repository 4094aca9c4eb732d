"""The realistic LDS-01 and Burger actuation models: what a real robot's driver and firmware would do."""

from __future__ import annotations

import math

import numpy as np
import pytest

from domain.scan import OBS_RANGE_MAX
from domain.world import parse_world
from sim.kinematics import Drive, Realism, integrate
from sim.lidar import LidarModel, scan, sense
from sim.vec_env import BatchedNavEnv, Randomisation

REAL = LidarModel.realistic()
DEG = math.pi / 180


def corridor(half_width: float = 1.0, length: float = 10.0):
    """A long corridor along x: walls at y = +-half_width, ends far away (beyond 3.5 m)."""
    return parse_world({
        "name": "corridor", "bounds": {"xmin": -length, "xmax": length, "ymin": -half_width, "ymax": half_width},
        "spawn": {"x": 0, "y": 0}, "walls": [
            {"center": [0, half_width + 0.05], "size": [2 * length, 0.1]},
            {"center": [0, -half_width - 0.05], "size": [2 * length, 0.1]},
            {"center": [length + 0.05, 0], "size": [0.1, 2 * half_width]},
            {"center": [-length - 0.05, 0], "size": [0.1, 2 * half_width]}],
        "training_goals": {"xmin": -1, "xmax": 1, "ymin": -0.1, "ymax": 0.1, "clearance": 0.1},
        "evaluation_goals": [[1.0, 0.0]]})


def box_room(side: float = 2.0):
    h = side / 2
    return parse_world({
        "name": "room", "bounds": {"xmin": -h, "xmax": h, "ymin": -h, "ymax": h}, "spawn": {"x": 0, "y": 0},
        "walls": [{"center": [h + 0.05, 0], "size": [0.1, side + 0.2]}, {"center": [-h - 0.05, 0], "size": [0.1, side + 0.2]},
                  {"center": [0, h + 0.05], "size": [side + 0.2, 0.1]}, {"center": [0, -h - 0.05], "size": [side + 0.2, 0.1]}],
        "training_goals": {"xmin": -0.5, "xmax": 0.5, "ymin": -0.5, "ymax": 0.5}, "evaluation_goals": [[0.5, 0.5]]})


def test_no_return_is_published_as_the_driver_does():
    world = corridor()
    pose = np.array([0.0, 0.0, 0.0])  # along the corridor: beam 0 and 180 see 10 m, beam 90 sees 1 m
    lds = scan(world, pose, lidar=REAL)
    rep = scan(world, pose, lidar=LidarModel.realistic(driver="rep117"))
    ideal = scan(world, pose)
    assert lds[0] == 0.0 and lds[180] == 0.0 and np.isinf(rep[0]) and ideal[0] == pytest.approx(3.5)
    assert lds[90] == pytest.approx(1.0, abs=1e-4) and rep[90] == lds[90]


def test_ranges_under_the_minimum_read_zero():
    world = corridor(half_width=0.2)
    pose = np.array([0.0, 0.1, 0.0])  # 0.1 m from the left wall, 0.3 m from the right one
    lds = scan(world, pose, lidar=REAL)
    assert lds[90] == 0.0  # true range 0.1 m < 0.12 m
    assert lds[270] == pytest.approx(0.3, abs=1e-4)


def test_the_scanner_sits_behind_the_turning_centre():
    world = box_room(2.0)
    lds = scan(world, np.array([0.0, 0.0, 0.0]), lidar=REAL)  # beam 0 looks at the wall at x = 1 from x = -0.032
    assert lds[0] == pytest.approx(1.032, abs=1e-4) and lds[180] == pytest.approx(0.968, abs=1e-4)
    assert lds[90] == pytest.approx(1.0, abs=1e-4)  # sideways the offset does not change the distance


def test_noise_grows_with_distance_as_the_datasheet_states():
    rng = np.random.default_rng(0)
    model = LidarModel.realistic()
    n = 40_000
    for distance, sigma in ((0.3, 0.010), (1.0, 0.035), (3.0, 0.105)):
        noise = rng.standard_normal((n, model.noise_channels)).astype(np.float32)
        noise[:, 1] = 10.0  # no dropouts (a draw far above every dropout probability)
        ranges = model.measure(np.full(n, distance), noise)
        kept = ranges[ranges > 0]
        assert np.std(kept) == pytest.approx(sigma, rel=0.05), distance


def test_dropouts_are_rarer_head_on_than_at_glancing_incidence():
    rng = np.random.default_rng(1)
    model = LidarModel.realistic()
    n = 50_000
    noise = rng.standard_normal((n, model.noise_channels)).astype(np.float32)
    head_on = model.measure(np.full(n, 1.0), noise, incidence=np.zeros(n))
    grazing = model.measure(np.full(n, 1.0), noise, incidence=np.full(n, 85 * DEG))
    assert np.mean(head_on == 0) == pytest.approx(model.dropout, abs=0.003)
    expected = model.dropout + model.glancing_dropout * (85 - 60) / 30
    assert np.mean(grazing == 0) == pytest.approx(expected, abs=0.01)


def test_glancing_beams_drop_out_in_a_real_scan():
    """Along a corridor, the beams that hit the walls at shallow angles are the ones that go missing."""
    world = corridor(half_width=0.5)
    rng = np.random.default_rng(2)
    scans = scan(world, np.zeros((400, 3)), rng, REAL)
    near_normal = np.r_[80:101, 260:281]  # within 10 deg of perpendicular to a wall
    shallow = np.r_[10:21, 160:171]  # 70-80 deg from the normal
    assert np.mean(scans[:, near_normal] == 0) < 0.03
    assert np.mean(scans[:, shallow] == 0) > 0.2  # expected 0.26


def test_a_turning_robot_sees_a_skewed_sweep():
    world = box_room(2.0)
    pose = np.array([0.2, -0.1, 0.3])
    v, w = 0.15, 1.5
    skewed = scan(world, pose, lidar=REAL, velocity=(v, w))
    lags = REAL.beam_lags()
    for beam in (0, 90, 200, 359):
        back = integrate(pose, -v * lags[beam], -w * lags[beam], 1.0)
        alone = sense(world.obstacles, back[None], REAL, np.array([beam]))[0, 0]
        assert skewed[beam] == pytest.approx(alone, abs=1e-5)
    assert lags[359] == 0 and lags[0] == pytest.approx(0.2 * 359 / 360)
    assert not np.allclose(skewed, scan(world, pose, lidar=REAL), atol=1e-3)


def test_firmware_clamps_each_wheel_so_a_sharp_turn_is_slower_and_wider():
    drive = Drive(1, Realism(wheel_saturation=True), dt=0.2)
    v, w = drive.apply(np.array([0.15]), np.array([1.5]))
    assert v[0] == pytest.approx(0.125) and w[0] == pytest.approx(1.1875)
    v, w = drive.apply(np.array([0.5]), np.array([5.0]))  # the command clamp first: 0.22 m/s, 2.84 rad/s
    assert v[0] == pytest.approx((0.22 + (0.22 - 2.84 * 0.08)) / 2)


def test_command_latency_applies_the_previous_command_first():
    world = box_room(3.0)
    realism = Realism(latency=0.08)
    env = BatchedNavEnv(world, 1, lidar=LidarModel(noise_sigma=0.0), realism=realism)
    env.reset()
    start = env.poses
    env.step(np.array([4]))  # from rest: 0.08 s standing still, then 0.12 s of (0.15, 1.5)
    np.testing.assert_allclose(env.poses, integrate(start, 0.15, 1.5, 0.12), atol=1e-12)
    mid = env.poses
    env.step(np.array([0]))  # 0.08 s more of the left turn, then the right turn
    expected = integrate(integrate(mid, 0.15, 1.5, 0.08), 0.15, -1.5, 0.12)
    np.testing.assert_allclose(env.poses, expected, atol=1e-12)


def test_realistic_env_observations_never_show_a_zero():
    env = BatchedNavEnv("stage2", 16, lidar=REAL, realism=Realism.realistic(), randomisation=Randomisation(), seed=3)
    obs = env.reset()
    rng = np.random.default_rng(0)
    seen_no_return = False
    for _ in range(200):
        obs, _, _, _, info = env.step(rng.integers(0, 5, 16))
        ranges = obs[:, :24]
        assert ranges.min() >= REAL.range_min - 0.05 and ranges.max() <= OBS_RANGE_MAX
        seen_no_return |= bool((ranges == OBS_RANGE_MAX).any())
    assert seen_no_return


def test_collisions_are_still_judged_from_the_true_clearance():
    """With the LDS-01 reading 0 under 0.12 m, the simulator's collision rule must not depend on the scan."""
    env = BatchedNavEnv(corridor(half_width=0.4), 1, lidar=REAL, realism=Realism())
    env.reset_to(0, (0.0, 0.0, math.pi / 2), (5.0, 0.0))
    outcomes = [int(env.step(np.array([2]))[4]["outcome"][0]) for _ in range(20)]
    assert 2 in outcomes  # drove into the wall 0.4 m ahead: (0.4 - 0.12) / 0.03 m per step = 10 steps
    assert outcomes.index(2) == 9


def test_randomised_episodes_draw_their_own_parameters():
    env = BatchedNavEnv("stage1", 8, lidar=REAL, realism=Realism.realistic(), randomisation=Randomisation(), seed=0)
    env.reset()
    params = env._params.copy()
    assert len(np.unique(params[:, 0])) == 8
    r = Randomisation()
    for column, (low, high) in enumerate((r.latency, r.range_noise, r.dropout, r.motor_noise)):
        assert (params[:, column] >= low).all() and (params[:, column] <= high).all()
