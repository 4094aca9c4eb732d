"""Ray casting, clearance, kinematics and the lidar model against hand-computed and reference values."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from domain.geometry import Obstacles, wrap_angle
from domain.scan import OBSERVED_BEAMS
from domain.world import load_world, parse_world
from sim.kinematics import Drive, Realism, integrate
from sim.lidar import LDS01, LidarModel, scan

DEG = math.pi / 180


def cast_one(world, x, y, yaw) -> float:
    return float(world.obstacles.cast([[x, y]], [yaw], [0.0])[0, 0])


def reference_cast(world, x: float, y: float, angle: float) -> float:
    """One ray, scalar maths over every edge and circle: the oracle for the batched code."""
    dx, dy = math.cos(angle), math.sin(angle)
    best = math.inf
    for x0, y0, x1, y1 in world.segments:
        ex, ey = x1 - x0, y1 - y0
        denom = dx * ey - dy * ex
        if abs(denom) < 1e-12:
            continue
        wx, wy = x0 - x, y0 - y
        t, u = (wx * ey - wy * ex) / denom, (wx * dy - wy * dx) / denom
        if t >= 0 and 0 <= u <= 1:
            best = min(best, t)
    for cx, cy, r in world.circles:
        wx, wy = cx - x, cy - y
        b = wx * dx + wy * dy
        disc = b * b - (wx * wx + wy * wy - r * r)
        if disc >= 0 and b - math.sqrt(disc) >= 0:
            best = min(best, b - math.sqrt(disc))
    return best


# ----- ray casting, hand-computed


def test_stage1_square_ranges_from_the_centre():
    w = load_world("stage1")
    assert cast_one(w, 0, 0, 0) == pytest.approx(1.85, abs=1e-5)
    assert cast_one(w, 0, 0, math.pi / 2) == pytest.approx(1.85, abs=1e-5)
    assert cast_one(w, 0, 0, math.pi / 4) == pytest.approx(1.85 * math.sqrt(2), abs=1e-5)
    assert cast_one(w, 0.5, -0.25, math.pi) == pytest.approx(2.35, abs=1e-5)


def test_beams_towards_a_stage2_cylinder():
    w = load_world("stage2")
    # Head-on along the diagonal to the cylinder at (0.6, 0.6), r = 0.15.
    assert cast_one(w, 0, 0, math.pi / 4) == pytest.approx(0.6 * math.sqrt(2) - 0.15, abs=1e-5)
    # Off-centre by 0.1 m: the chord meets the circle at x = 0.6 - sqrt(0.15^2 - 0.1^2).
    assert cast_one(w, 0, 0.7, 0) == pytest.approx(0.6 - math.sqrt(0.15**2 - 0.1**2), abs=1e-5)
    # Passing 0.16 m beside it: the beam reaches the wall instead.
    assert cast_one(w, 0, 0.76, 0) == pytest.approx(1.85, abs=1e-5)


def test_rotated_stage3_box_by_hand():
    w = load_world("stage3")
    cx, cy, yaw = 1.953, -1.913, 52 * DEG  # box 0.85 x 0.40 rotated 52 degrees
    # A point 1 m from the centre along the box's local -y axis, looking back along +y: hits the long face
    # at local y = -0.2 after 0.8 m; turned by 20 degrees it meets the same face after 0.8 / cos 20.
    x, y = cx + math.sin(yaw), cy - math.cos(yaw)
    assert cast_one(w, x, y, yaw + math.pi / 2) == pytest.approx(0.8, abs=1e-5)
    assert cast_one(w, x, y, yaw + math.pi / 2 + 20 * DEG) == pytest.approx(0.8 / math.cos(20 * DEG), abs=1e-5)


@pytest.mark.parametrize("name", ["stage2", "stage3", "stage4"])
def test_batched_rays_match_the_scalar_reference(name):
    w = load_world(name)
    b = w.bounds
    rng = np.random.default_rng(7)
    n = 120  # some origins lie outside the arena, exercising the every-edge fallback
    origins = np.c_[rng.uniform(b.xmin - 0.5, b.xmax + 0.5, n), rng.uniform(b.ymin - 0.5, b.ymax + 0.5, n)]
    yaws = rng.uniform(-math.pi, math.pi, n)
    offsets = LDS01.offsets(OBSERVED_BEAMS)
    got = w.obstacles.cast(origins, yaws, offsets)
    free = w.obstacles.clearance(origins) > 0
    for i in np.flatnonzero(free):
        want = [reference_cast(w, *origins[i], yaws[i] + o) for o in offsets]
        np.testing.assert_allclose(got[i], want, atol=5e-5, rtol=1e-5)
    assert np.all(got[~free] == 0)  # inside an obstacle every beam is blocked


def test_nothing_to_hit_reads_infinity():
    w = parse_world({**load_world("stage1").model_dump(exclude={"source"}), "walls": []})
    assert np.isinf(w.obstacles.cast([[0, 0]], [0], [0, 1, 2])).all()


# ----- clearance


def test_clearance_is_signed_distance():
    w = load_world("stage2")
    pts = np.array([[0, 0], [1.7, 0], [1.9, 0], [2.5, 0], [0.6, 0.6], [0.6, 0.8]])
    want = [math.hypot(0.6, 0.6) - 0.15, 0.15, -0.05, 0.5, -0.15, 0.05]
    np.testing.assert_allclose(w.obstacles.clearance(pts), want, atol=1e-12)
    assert w.clearance(0, 0) == pytest.approx(want[0])


def test_skipping_back_edges_changes_no_result():
    w = load_world("stage4")
    every_edge = Obstacles(w.segments, w.circles)  # no region: nothing skipped
    rng = np.random.default_rng(3)
    pts = rng.uniform(-3, 3, (500, 2))
    yaws = rng.uniform(-3, 3, 500)
    np.testing.assert_array_equal(w.obstacles.clearance(pts), every_edge.clearance(pts))
    np.testing.assert_array_equal(w.obstacles.cast(pts, yaws, [0, 1]), every_edge.cast(pts, yaws, [0, 1]))


def test_obstacles_reject_malformed_arrays():
    with pytest.raises(ValueError, match="four per box"):
        Obstacles(np.zeros((3, 4)), np.zeros((0, 3)))
    with pytest.raises(ValueError, match="radii"):
        Obstacles(np.zeros((0, 4)), [[0, 0, -1]])


# ----- kinematics


def test_arc_matches_closed_form_and_fine_integration():
    pose = np.array([0.3, -0.2, 0.4])
    v, w, dt = 0.15, 1.5, 0.2
    got = integrate(pose[None], np.array([v]), np.array([w]), dt)[0]
    th = pose[2] + w * dt
    closed = [pose[0] + v / w * (math.sin(th) - math.sin(pose[2])),
              pose[1] - v / w * (math.cos(th) - math.cos(pose[2])), th]
    np.testing.assert_allclose(got, closed, atol=1e-15)
    ode = solve_ivp(lambda t, s: [v * math.cos(s[2]), v * math.sin(s[2]), w], (0, dt), pose, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(got, ode.y[:, -1], atol=1e-11)


def test_straight_line_limit_is_exact_and_continuous():
    pose = np.array([[1.0, 2.0, 0.3]])
    straight = integrate(pose, np.array([0.15]), np.array([0.0]), 0.2)[0]
    np.testing.assert_allclose(straight, [1 + 0.03 * math.cos(0.3), 2 + 0.03 * math.sin(0.3), 0.3], atol=1e-15)
    nearly = integrate(pose, np.array([0.15]), np.array([1e-9]), 0.2)[0]
    np.testing.assert_allclose(nearly, straight, atol=1e-11)


def test_full_turn_returns_home_and_yaw_wraps():
    home = np.array([[0.5, 0.5, 3.0]])
    back = integrate(home, np.array([0.15]), np.array([2 * math.pi / 0.2]), 0.2)[0]
    np.testing.assert_allclose(back[:2], home[0, :2], atol=1e-12)
    assert -math.pi <= back[2] < math.pi and wrap_angle(back[2] - 3.0) == pytest.approx(0, abs=1e-12)


def test_wheel_saturation_clips_each_wheel():
    drive = Drive(1, Realism(wheel_saturation=True), dt=0.2)
    v, w = drive.apply(np.array([0.15]), np.array([1.5]))
    # Right wheel 0.15 + 1.5 * 0.08 = 0.27 -> 0.22, left 0.03.
    assert v[0] == pytest.approx((0.22 + 0.03) / 2) and w[0] == pytest.approx((0.22 - 0.03) / 0.16)


def test_acceleration_limit_ramps_from_rest():
    drive = Drive(2, Realism(acceleration_limit=True), dt=0.2)
    v, w = drive.apply(np.array([0.15, 0.15]), np.array([1.5, -1.5]))
    np.testing.assert_allclose(w, [0.64, -0.64])  # 3.2 rad/s^2 * 0.2 s
    np.testing.assert_allclose(v, [0.15, 0.15])  # within 2.5 m/s^2 * 0.2 s
    v, w = drive.apply(np.array([0.15, 0.15]), np.array([1.5, -1.5]))
    np.testing.assert_allclose(w, [1.28, -1.28])
    drive.stop([0])
    assert drive.apply(np.array([0.15, 0.15]), np.array([1.5, -1.5]))[1][0] == pytest.approx(0.64)


def test_motor_noise_has_the_configured_spread():
    realism = Realism(motor_noise=True, linear_noise=0.02, angular_noise=0.1)
    drive = Drive(20000, realism, dt=0.2)
    noise = np.random.default_rng(0).standard_normal((20000, drive.noise_channels))
    v, w = drive.apply(np.full(20000, 0.15), np.zeros(20000), noise)
    assert np.std(v) == pytest.approx(0.02, rel=0.05) and np.mean(v) == pytest.approx(0.15, abs=1e-3)
    assert np.std(w) == pytest.approx(0.1, rel=0.05)
    assert Drive(1, Realism(), 0.2).noise_channels == 0


def test_realism_rejects_nonsense():
    with pytest.raises(ValueError, match="max_wheel_speed"):
        Realism(max_wheel_speed=0)


# ----- lidar


def test_full_scan_beam_order_is_counter_clockwise_from_heading():
    w = load_world("stage1")
    one_cylinder = parse_world({**w.model_dump(exclude={"source"}), "cylinders": [{"center": [0, 1], "radius": 0.2}]})
    ranges = scan(one_cylinder, np.array([0.0, 0.0, 0.0]))
    assert ranges.shape == (360,) and ranges.dtype == np.float32
    assert ranges[90] == pytest.approx(0.8, abs=1e-5)  # the cylinder is on the left
    assert ranges[270] == pytest.approx(1.85, abs=1e-5)
    turned = scan(one_cylinder, np.array([[0.0, 0.0, math.pi / 2], [0.0, 0.0, math.pi]]))
    assert turned.shape == (2, 360)
    assert turned[0, 0] == pytest.approx(0.8, abs=1e-5) and turned[1, 270] == pytest.approx(0.8, abs=1e-5)


def test_no_return_reads_range_max_and_noise_has_sigma():
    lidar = LidarModel()
    rng = np.random.default_rng(1)
    distances = np.r_[np.full(50000, 1.0), np.full(10, 4.0), np.full(10, np.inf), [0.0]].astype(np.float32)
    ranges = lidar.measure(distances, rng.standard_normal(distances.shape + (1,), dtype=np.float32))
    assert np.all(ranges[50000:50020] == 3.5)
    assert np.std(ranges[:50000]) == pytest.approx(0.01, rel=0.03)
    assert np.mean(ranges[:50000]) == pytest.approx(1, abs=2e-4)
    assert ranges.min() >= 0 and ranges.max() <= 3.5
    np.testing.assert_array_equal(lidar.measure(distances), np.minimum(distances, 3.5))


def test_scan_noise_is_reproducible_and_validates_poses():
    w = load_world("stage2")
    a = scan(w, np.zeros(3), np.random.default_rng(5))
    b = scan(w, np.zeros(3), np.random.default_rng(5))
    np.testing.assert_array_equal(a, b)
    assert 0 < np.abs(a - scan(w, np.zeros(3))).max() < 0.06
    with pytest.raises(ValueError, match="poses"):
        scan(w, np.zeros((2, 2)))


def test_observed_beams_are_every_fifteen_degrees():
    assert list(OBSERVED_BEAMS) == list(range(0, 360, 15))
    np.testing.assert_allclose(LDS01.offsets(OBSERVED_BEAMS)[[1, 6]], [15 * DEG, 90 * DEG])


def test_a_box_covering_the_region_still_counts():
    box = np.array([[-2, -2, 2, -2], [2, -2, 2, 2], [2, 2, -2, 2], [-2, 2, -2, -2]], dtype=float)  # CCW
    obstacles = Obstacles(box, np.zeros((0, 3)), region=(-1, 1, -1, 1))
    assert obstacles.clearance([[0.0, 0.5]])[0] == pytest.approx(-1.5)
    assert np.all(obstacles.cast([[0.0, 0.0]], [0.0], [0.0, 1.0]) == 0)
