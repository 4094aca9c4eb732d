"""Tracking accuracy on rendered 1920 x 1080 frames of the reference set-up (see sim/camera_scenes.py):
stage3, wide-angle lens (k1 = -0.2), 0.12 m marker 0.20 m up, noise sigma 3, gain drift, motion blur up to
5 px, a TurtleBot3 Burger driven at its limits (0.22 m/s, 2.84 rad/s)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from domain.camera import project
from sim import camera_scenes
from sim.render import RobotView
from tracker.accuracy import compare
from tracker.config import TrackerConfig
from tracker.filter import COASTING, LOST, TRACKING, wrap
from tracker.floor import FloorModel, normalised_from_pixel_homography
from tracker.marker_fit import fit_square
from tracker.pipeline import TrackerPipeline
from tracker.pose_files import TruthRow

DT = 1 / 60


def _config(r, whitelist=None, **overrides) -> TrackerConfig:
    """The tracker configuration matching the rendered scene (``overrides``: any TrackerConfig field)."""
    return TrackerConfig(**camera_scenes.tracker_fields(r, whitelist, **overrides))


@pytest.fixture(scope="module")
def renderer():
    return camera_scenes.renderer(1920, 1080)


def track(renderer, robots, whitelist, occlusions=None, **config):
    """Run the pipeline over rendered frames; (frame, pose) rows and the truth rows."""
    pipe = TrackerPipeline(_config(renderer, whitelist, **config))
    poses, truth = [], []
    for f in camera_scenes.render_frames(renderer, robots, occlusions):
        poses += [(f.index, p) for p in pipe.process(f.image, f.t)]
        truth += [TruthRow(f.index, f.t, whitelist.get(mid, f"id{mid}"), x, y, yaw, vis)
                  for mid, x, y, yaw, vis in f.truth]
    return pipe, poses, truth


def test_moving_robot_meets_the_accuracy_targets(renderer):
    traj = camera_scenes.burger_trajectory(240, DT, (0.6, -3.4, 0.5), seed=3)
    pipe, poses, truth = track(renderer, {0: traj}, {0: "tb3_1"})
    report = compare(poses, truth)
    assert report.visible == 240
    assert report.position_p95_mm <= 15.0, report.text()
    assert report.yaw_p95_deg <= 1.0, report.text()
    assert report.detection_rate >= 0.99, report.text()
    assert report.wrong_id == 0
    assert pipe.status()["found_by"]["predicted"] >= 200, "tracking mode should carry the robot, not the detector"


@pytest.mark.parametrize("yaw", [0.0, 1.2, math.pi / 2, -2.5])
def test_square_fit_recovers_centre_yaw_and_size_from_noisy_edges_with_outliers(yaw):
    rng = np.random.default_rng(2)
    centre, half = np.array([1.2, -0.7]), 0.06
    local_corners = np.array([[-half, half], [half, half], [half, -half], [-half, -half]])  # ArUco order
    rot = np.array([[math.cos(yaw), -math.sin(yaw)], [math.sin(yaw), math.cos(yaw)]])
    corners = local_corners @ rot.T + centre
    s = np.linspace(1 / 6, 5 / 6, 25)[:, None]
    points = np.concatenate([corners[k] + s * (corners[(k + 1) % 4] - corners[k]) for k in range(4)])
    points += rng.normal(0, 0.0003, points.shape)
    sides = np.repeat(np.arange(4), 25)
    points[[30, 31, 32]] += 0.005  # something lying across side 1
    fit = fit_square(points, sides)
    assert math.hypot(fit.x - centre[0], fit.y - centre[1]) < 2e-4
    assert abs(wrap(fit.yaw - yaw)) < math.radians(0.1)
    assert fit.size_x == pytest.approx(0.12, abs=5e-4) and fit.size_y == pytest.approx(0.12, abs=5e-4)
    assert fit.inliers < 1.0
    assert fit_square(points[sides != 2], sides[sides != 2]) is None, "a hidden side cannot be fitted"


def test_floor_model_recovers_the_camera_from_the_homography_and_projects_like_opencv(renderer):
    config = _config(renderer)
    floor = FloorModel(config.K, config.D, config.floor_homography)
    assert np.abs(floor.center - renderer.mount.position).max() < 0.003  # metres
    rng = np.random.default_rng(0)
    pts = rng.uniform([0.0, -4.0], [4.0, 0.0], (200, 2))
    px = floor.plane_to_image(pts, 0.2)
    reference = project(np.column_stack([pts, np.full(len(pts), 0.2)]), renderer.camera, renderer.mount)
    assert np.abs(px - reference).max() < 0.05  # pixels
    assert np.abs(floor.image_to_plane(px, 0.2) - pts).max() < 1e-4  # and back onto the marker plane
    H_px = floor.H @ np.linalg.inv(config.K)
    assert np.allclose(normalised_from_pixel_homography(H_px, config.K), floor.H)
    mirrored = np.diag([1.0, -1.0, 1.0]) @ config.floor_homography  # a calibration with the y axis flipped
    with pytest.raises(ValueError, match="mirrored"):
        FloorModel(config.K, config.D, mirrored)


def test_parallax_correction_matters_at_the_arena_corners(renderer):
    spots = [(0.3, -0.3), (3.7, -0.3), (3.7, -3.7), (0.3, -3.7), (2.0, -2.7)]
    robots = {0: camera_scenes.Trajectory(np.arange(len(spots)) * 1.0, np.array([(x, y, 0.7) for x, y in spots]),
                                      np.zeros((len(spots), 2)))}
    frames = list(camera_scenes.render_frames(renderer, robots, vary_gain=False))

    def errors(height: float) -> np.ndarray:
        out = []
        for f in frames:  # a fresh pipeline per frame: each spot is found by the full-frame search
            pose = TrackerPipeline(_config(renderer, marker_height=height)).process(f.image, f.t)[0]
            assert pose.state == TRACKING
            out.append(math.hypot(pose.x - f.truth[0][1], pose.y - f.truth[0][2]))
        return np.array(out)

    corrected, uncorrected = errors(0.20), errors(0.0)
    assert corrected.max() < 0.005
    assert uncorrected[:4].min() > 0.100, f"without the correction the corners are off by {uncorrected[:4]} m"


def test_a_marker_off_the_robot_centre_still_gives_the_robot_centre():
    r = camera_scenes.renderer(1280, 720, marker_offset=(-0.04, 0.02))  # behind the centre and to the left
    for yaw in (0.0, 1.0, 2.5, -2.0):
        image = r.render([RobotView((1.5, -2.5, yaw), 0)], 0.0)[0]
        pose = TrackerPipeline(_config(r)).process(image, 0.0)[0]
        assert math.hypot(pose.x - 1.5, pose.y + 2.5) < 0.003 and abs(wrap(pose.yaw - yaw)) < math.radians(1)
        ignored = TrackerPipeline(_config(r, marker_offset=(0.0, 0.0))).process(image, 0.0)[0]
        assert math.hypot(ignored.x - 1.5, ignored.y + 2.5) == pytest.approx(math.hypot(0.04, 0.02), abs=0.003)


def test_several_robots_side_by_side_and_unknown_ids_never_confuse_identities(renderer):
    n = 120
    a = camera_scenes.burger_trajectory(n, DT, (1.2, -1.5, 0.3), seed=1)
    # tb3_2 drives alongside tb3_1, 0.22 m to its side: each marker lies inside the other's search window.
    b = camera_scenes.Trajectory(a.t, a.poses + [0.0, -0.22, 0.0], a.velocity)
    stranger = camera_scenes.burger_trajectory(n, DT, (3.0, -3.0, 1.0), seed=4)
    whitelist = {0: "tb3_1", 1: "tb3_2"}
    pipe, poses, truth = track(renderer, {0: a, 1: b, 7: stranger}, whitelist)
    assert {p.namespace for _, p in poses} == {"tb3_1", "tb3_2"}, "an unknown id must never yield a pose"
    report = compare(poses, [row for row in truth if row.robot in whitelist.values()])
    assert report.wrong_id == 0 and report.detection_rate >= 0.99, report.text()
    assert report.position_p95_mm <= 15.0 and report.yaw_p95_deg <= 1.0, report.text()
    assert pipe.faults["unknown_id"] > 0


def test_a_second_marker_with_the_same_id_cannot_teleport_the_pose(renderer):
    real = camera_scenes.burger_trajectory(60, DT, (1.0, -2.0, 0.0), seed=6)
    pipe = TrackerPipeline(_config(renderer))
    coasting = []
    for i in range(60):
        hidden = (-0.2, -0.2, 1.2, 1.2) if i >= 30 else None
        views = [RobotView(tuple(real.poses[i]), 0, tuple(real.velocity[i]), hidden)]
        if i >= 30:  # the real marker is hidden and an impostor with its id shows up 1.5 m away
            views.append(RobotView((2.5, -2.0, 1.0), 0))
        pose = pipe.process(renderer.render(views, i * DT)[0], i * DT)[0]
        if pose.state == COASTING:
            coasting.append(math.hypot(pose.x - real.poses[i][0], pose.y - real.poses[i][1]))
    assert len(coasting) >= 15 and max(coasting) < 0.05, "while coasting the pose must stay with the real robot"
    assert pipe.faults["gated"] > 0


def test_another_marker_where_a_hidden_robot_is_predicted_is_not_taken_for_it(renderer):
    pipe = TrackerPipeline(_config(renderer))
    states = []
    for i in range(40):
        views = [RobotView((2.0, -1.0, 0.5), 0, occlusion=(-0.2, -0.2, 1.2, 1.2) if i >= 20 else None)]
        if i >= 20:  # tb3_1 is covered; a stranger's marker turns up right where it is predicted
            views.append(RobotView((2.01, -1.0, 0.5), 5))
        states.append(pipe.process(renderer.render(views, i * DT)[0], i * DT)[0].state)
    assert set(states[:20]) == {TRACKING} and TRACKING not in states[20:]
    assert pipe.faults["id_not_verified"] > 0


def test_occlusion_coasts_then_loses_within_the_timeout_and_reacquires_at_once(renderer):
    n = 110
    traj = camera_scenes.burger_trajectory(n, DT, (2.6, -0.8, -0.3), seed=5)
    short, long_ = range(30, 40), range(60, 90)  # 10 frames (0.17 s), 30 frames (0.5 s)
    hide = (-0.2, -0.2, 1.2, 1.2)  # the whole marker and some plate
    occlusions = {i: {0: hide} for i in [*short, *long_]}
    _, poses, truth = track(renderer, {0: traj}, {0: "tb3_1"}, occlusions)
    states = [p.state for _, p in poses]
    assert all(s == TRACKING for s in states[:30])
    assert all(s == COASTING for s in states[30:40]), "a short occlusion is bridged by coasting"
    assert TRACKING in states[40:42], "re-acquired within 2 frames after the occlusion"
    lost_at = states.index(LOST, 60)
    assert (lost_at - 59) * DT <= 0.3 + 1e-9, "lost must be reported within 0.3 s of the last detection"
    assert all(s == COASTING for s in states[60:lost_at]) and all(s == LOST for s in states[lost_at:90])
    assert all(not p.valid and math.isnan(p.x) for _, p in poses[lost_at:90])
    assert TRACKING in states[90:92], "re-acquired within 2 frames after a long occlusion"
    report = compare(poses, truth)
    assert report.wrong_id == 0 and report.detection_rate >= 0.99 and report.position_p95_mm <= 15.0
