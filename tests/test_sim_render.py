"""Overhead renderer: its ground truth must agree with what OpenCV's ArUco detector finds in its frames."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from domain.camera import CameraPose, default_camera, project
from domain.world import load_world
from sim.render import OverheadRenderer, RenderOptions, RobotView, ShadowBand
from sim.scene import WALL_SIDE, WALL_TOP

WORLD = load_world("stage2")
# Robots placed clear of the floor markers and the cylinders, each with its own id.
ROBOTS = [RobotView((0.25, 0.15, 0.5), 0), RobotView((-1.3, -0.9, 2.2), 1), RobotView((1.2, 1.25, -1.1), 2),
          RobotView((0.0, -1.4, 3.0), 3)]


def detect(frame: np.ndarray, dictionary: str) -> dict[int, np.ndarray]:
    """ArUco detection with sub-pixel corners; a 3 px refinement window stays inside the one-module
    quiet border, so neighbouring dark pixels (robot body, floor) do not pull the corners."""
    params = cv2.aruco.DetectorParameters()
    params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
    params.cornerRefinementWinSize = 3
    params.relativeCornerRefinmentWinSize = 0.6
    params.cornerRefinementMinAccuracy = 0.01
    detector = cv2.aruco.ArucoDetector(cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, dictionary)), params)
    corners, ids, _ = detector.detectMarkers(cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY))
    return {} if ids is None else {int(i): c.reshape(4, 2) for i, c in zip(ids.ravel(), corners)}


@pytest.fixture(scope="module")
def cam_1080():
    return default_camera(WORLD, 1920, 1080)


@pytest.fixture(scope="module")
def plain(cam_1080):
    return OverheadRenderer(WORLD, cam_1080, options=RenderOptions(), seed=0)


def assert_robots_found(frame, truth, tolerance_px=1.0):
    found = detect(frame, "DICT_4X4_50")
    assert sorted(found) == sorted(r.marker_id for r in truth.robots)
    for robot in truth.robots:
        assert robot.in_view
        error = np.abs(found[robot.marker_id] - robot.marker_corners_px).max()
        assert error < tolerance_px, f"marker {robot.marker_id}: corners off by {error:.2f} px"


def test_robot_markers_are_detected_at_their_true_corners(plain):
    assert_robots_found(*plain.render(ROBOTS))


def test_floor_markers_are_detected_with_their_ids(plain):
    frame, truth = plain.render(ROBOTS)
    found = detect(frame, WORLD.markers.dictionary)
    assert {m.id for m in truth.floor_markers} == {m.id for m in WORLD.markers.items} <= set(found)
    for marker in truth.floor_markers:
        assert marker.in_view and np.abs(found[marker.id] - marker.corners_px).max() < 1.0


def test_truth_is_cv2_project_points_of_the_3d_corners(plain):
    _, truth = plain.render([RobotView((0.4, -0.3, 1.0), 5)])
    c, s = math.cos(1.0), math.sin(1.0)
    local = np.array([[-0.06, 0.06], [0.06, 0.06], [0.06, -0.06], [-0.06, -0.06]])
    world = local @ np.array([[c, s], [-s, c]]) + [0.4, -0.3]
    px = cv2.projectPoints(np.column_stack([world, np.full(4, 0.20)]), plain.mount.rvec, plain.mount.t,
                           plain.camera.K, plain.camera.D)[0].reshape(4, 2)
    np.testing.assert_allclose(truth.robots[0].marker_corners_px, px, atol=1e-9)


def test_marker_x_axis_points_along_the_heading(plain):
    for yaw in (0.0, 1.2, -2.4):
        _, truth = plain.render([RobotView((0.3, 0.1, yaw), 0)])
        corners = truth.robots[0].marker_corners_px
        ahead = project(np.array([[0.3, 0.1, 0.2], [0.3 + math.cos(yaw), 0.1 + math.sin(yaw), 0.2]]),
                        plain.camera, plain.mount)
        edge, heading = corners[1] - corners[0], ahead[1] - ahead[0]
        assert np.dot(edge, heading) / np.linalg.norm(edge) / np.linalg.norm(heading) > 0.99


def test_marker_offset_moves_the_marker_in_the_robot_frame(cam_1080):
    r = OverheadRenderer(WORLD, cam_1080, options=RenderOptions(marker_offset=(0.05, 0.0)))
    _, truth = r.render([RobotView((0.0, 0.0, math.pi / 2), 0)])
    expected = project(np.array([[0.0, 0.05, 0.2]]), r.camera, r.mount)[0]  # 5 cm ahead of a robot facing +y
    np.testing.assert_allclose(truth.robots[0].marker_center_px, expected, atol=1e-9)


def test_markers_survive_noise_gain_shadow_and_motion_blur(cam_1080):
    options = RenderOptions(exposure=0.02, noise_sigma=3.0, gain=0.85,
                            shadow=ShadowBand(through=(0.3, 0.0), angle_deg=30, width=0.6, darkness=0.5))
    r = OverheadRenderer(WORLD, cam_1080, options=options, seed=3)
    moving = [RobotView(v.pose, v.marker_id, velocity=(0.5, 0.5)) for v in ROBOTS]
    frame, truth = r.render(moving)
    assert all(2.0 < robot.blur_px < 3.5 for robot in truth.robots)
    assert_robots_found(frame, truth)


def test_same_seed_same_frames_other_seed_other_noise():
    cam = default_camera(WORLD, 640, 360)
    options = RenderOptions(noise_sigma=4.0, exposure=0.03)
    views = [RobotView((0.2, 0.3, 0.4), 0, velocity=(0.6, 1.0))]
    a, b, c = (OverheadRenderer(WORLD, cam, options=options, seed=s) for s in (7, 7, 8))
    frames_a = [a.render(views)[0] for _ in range(2)]
    frames_b = [b.render(views)[0] for _ in range(2)]
    assert all(np.array_equal(x, y) for x, y in zip(frames_a, frames_b))
    assert not np.array_equal(frames_a[0], frames_a[1])  # fresh noise each frame
    assert not np.array_equal(frames_a[0], c.render(views)[0])
    a.restart()  # a renderer shared by several sequences (camera_scenes.renderer is cached) starts each afresh
    assert all(np.array_equal(a.render(views)[0], x) for x in frames_a)


def test_occluded_marker_is_not_detected_but_kept_in_truth(plain):
    views = [RobotView((0.25, 0.15, 0.5), 0, occlusion=(-0.1, 0.3, 0.7, 0.7)), ROBOTS[1]]
    frame, truth = plain.render(views)
    assert set(detect(frame, "DICT_4X4_50")) == {1}
    assert truth.robots[0].in_view


@pytest.mark.parametrize("yaw, across", [(0.0, 1), (math.pi / 2, 0)])  # world x: image rows; world y: columns
def test_motion_blur_smears_along_the_motion_only(cam_1080, yaw, across):
    r = OverheadRenderer(WORLD, cam_1080, options=RenderOptions(exposure=0.04))
    still, _ = r.render([RobotView((0.3, 0.2, yaw), 0)])
    moving, truth = r.render([RobotView((0.3, 0.2, yaw), 0, velocity=(0.5, 0.0))])
    step = 0.01 * np.array([math.cos(yaw), math.sin(yaw), 0.0])
    ends = project(np.array([0.3, 0.2, 0.2]) + np.array([-step, step]), r.camera, r.mount)  # the marker's travel
    assert truth.robots[0].blur_px == pytest.approx(np.linalg.norm(ends[1] - ends[0]), rel=1e-6)
    x0, y0 = np.floor(truth.robots[0].marker_corners_px.min(axis=0)).astype(int)
    x1, y1 = np.ceil(truth.robots[0].marker_corners_px.max(axis=0)).astype(int)

    def sharpness(axis):  # how much of the still frame's gradient energy the moving frame keeps
        grey = [cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)[y0:y1, x0:x1].astype(float) for img in (moving, still)]
        return float(np.sum(np.diff(grey[0], axis=axis) ** 2) / np.sum(np.diff(grey[1], axis=axis) ** 2))

    assert sharpness(across) < 0.3 and sharpness(1 - across) > 2 * sharpness(across)
    far = np.ones(still.shape[:2], bool)
    far[y0 - 80:y1 + 80, x0 - 80:x1 + 80] = False
    assert np.array_equal(moving[far], r.background[far])  # only the robot's region is touched


def test_gain_and_noise_statistics():
    cam = default_camera(WORLD, 640, 360)
    gained = OverheadRenderer(WORLD, cam, options=RenderOptions(gain=0.5))
    frame, _ = gained.render()
    expected = np.clip(gained.background * 0.5, 0, 255)
    assert np.abs(frame - expected).max() <= 1.0
    noisy = OverheadRenderer(WORLD, cam, options=RenderOptions(noise_sigma=5.0))
    frame, _ = noisy.render()
    lit = (noisy.background > 20) & (noisy.background < 235)  # away from clipping
    assert 4.5 < np.std(frame[lit].astype(float) - noisy.background[lit]) < 5.5


def test_shadow_band_darkens_the_floor_it_crosses():
    cam = default_camera(WORLD, 640, 360)
    band = ShadowBand(through=(0.0, 0.0), angle_deg=0.0, width=0.4, darkness=0.6, softness=0.05)
    lit = OverheadRenderer(WORLD, cam, seed=1).background.astype(float)
    shaded = OverheadRenderer(WORLD, cam, options=RenderOptions(shadow=band), seed=1).background.astype(float)
    mount = CameraPose.from_world(WORLD)
    inside, outside = np.round(project(np.array([[0.0, 0.05, 0.0], [0.0, 0.5, 0.0]]), cam, mount)).astype(int)
    np.testing.assert_allclose(shaded[inside[1], inside[0]] / lit[inside[1], inside[0]], 0.4, atol=0.02)
    np.testing.assert_array_equal(shaded[outside[1], outside[0]], lit[outside[1], outside[0]])


def test_walls_are_drawn_in_3d_with_parallax(plain):
    """From the centre the east wall's inner face is visible between its floor edge and its top edge, so
    the floor just under the wall shows the wall's side and its top appears further out."""
    bg = plain.background.astype(int)
    pts = np.array([[1.80, 0.0, 0.0],     # open floor
                    [1.87, 0.0, 0.0],     # under the wall (its inner face is at x = 1.85)
                    [1.95, 0.0, 0.25]])   # on the wall's top
    (fu, fv), (su, sv), (tu, tv) = np.round(project(pts, plain.camera, plain.mount)).astype(int)
    assert np.abs(bg[sv, su] - WALL_SIDE).max() <= 2
    assert np.abs(bg[tv, tu] - WALL_TOP).max() <= 2
    assert np.abs(bg[fv, fu] - WALL_SIDE).max() > 10


def test_robot_out_of_view_and_bad_input(plain):
    frame, truth = plain.render([RobotView((25.0, 0.0, 0.0), 0)])
    assert not truth.robots[0].in_view and np.array_equal(frame, plain.background)
    with pytest.raises(ValueError, match="not in DICT_4X4_50"):
        plain.render([RobotView((0.0, 0.0, 0.0), 50)])
    with pytest.raises(ValueError, match="unknown ArUco dictionary"):
        RenderOptions(marker_dictionary="DICT_9X9_1")
    with pytest.raises(ValueError, match="occlusion"):
        RobotView((0.0, 0.0, 0.0), 0, occlusion=(0.5, 0.0, 0.2, 1.0))
