"""Camera model: ROS camera_info files, extrinsics, projection and its inverse."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
import yaml

from domain.camera import CameraInfo, CameraInfoError, CameraPose, default_camera, project, undistort_pixels
from domain.world import load_world
from sim.scene import normalized_map

# Written in the layout of ROS camera_calibration_parsers (e.g. ~/.ros/camera_info/overhead.yaml).
ROS_FILE = """\
image_width: 1280
image_height: 720
camera_name: overhead
camera_matrix:
  rows: 3
  cols: 3
  data: [902.5, 0, 641.25, 0, 901.75, 359.5, 0, 0, 1]
distortion_model: plumb_bob
distortion_coefficients:
  rows: 1
  cols: 5
  data: [-0.21, 0.035, 0.0007, -0.0004, 0]
rectification_matrix:
  rows: 3
  cols: 3
  data: [1, 0, 0, 0, 1, 0, 0, 0, 1]
projection_matrix:
  rows: 3
  cols: 4
  data: [880.1, 0, 640.2, 0, 0, 885.3, 358.9, 0, 0, 0, 1, 0]
"""


def write(tmp_path, text: str, name: str = "camera.yaml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_ros_layout_loads(tmp_path):
    cam = CameraInfo.load(write(tmp_path, ROS_FILE))
    assert (cam.width, cam.height, cam.name) == (1280, 720, "overhead")
    np.testing.assert_array_equal(cam.K, [[902.5, 0, 641.25], [0, 901.75, 359.5], [0, 0, 1]])
    np.testing.assert_array_equal(cam.D, [-0.21, 0.035, 0.0007, -0.0004, 0])
    np.testing.assert_array_equal(cam.R, np.eye(3))
    assert cam.P.shape == (3, 4) and cam.P[1, 1] == 885.3


def test_save_load_round_trip_in_ros_layout(tmp_path):
    cam = default_camera(load_world("stage2"), 1920, 1080)
    path = tmp_path / "saved.yaml"
    cam.save(path)
    back = CameraInfo.load(path)
    assert (back.width, back.height, back.name) == (cam.width, cam.height, cam.name)
    for name in ("K", "D", "R", "P"):
        np.testing.assert_array_equal(getattr(back, name), getattr(cam, name))
    raw = yaml.safe_load(path.read_text())
    assert list(raw) == ["image_width", "image_height", "camera_name", "camera_matrix", "distortion_model",
                         "distortion_coefficients", "rectification_matrix", "projection_matrix"]
    assert raw["distortion_model"] == "plumb_bob"
    assert (raw["distortion_coefficients"]["rows"], raw["distortion_coefficients"]["cols"]) == (1, 5)
    assert raw["camera_matrix"]["rows"] == 3 and len(raw["camera_matrix"]["data"]) == 9


@pytest.mark.parametrize("field", ["image_width", "image_height", "camera_matrix", "distortion_model",
                                   "distortion_coefficients"])
def test_missing_field_is_named_with_the_file(tmp_path, field):
    data = yaml.safe_load(ROS_FILE)
    del data[field]
    path = write(tmp_path, yaml.safe_dump(data), "broken_calib.yaml")
    with pytest.raises(CameraInfoError) as err:
        CameraInfo.load(path)
    assert str(path) in str(err.value) and f"'{field}'" in str(err.value)


def test_missing_matrix_data_is_named(tmp_path):
    data = yaml.safe_load(ROS_FILE)
    del data["camera_matrix"]["data"]
    with pytest.raises(CameraInfoError, match=r"camera_matrix\.data"):
        CameraInfo.load(write(tmp_path, yaml.safe_dump(data)))


@pytest.mark.parametrize("edit, expected", [
    (lambda d: d["camera_matrix"].update(rows=2, cols=3, data=[1, 0, 0, 0, 1, 0]), r"camera_matrix.*3 x 3"),
    (lambda d: d["distortion_coefficients"].update(data=[0.1, 0.2]), r"distortion_coefficients"),
    (lambda d: d.update(distortion_model="equidistant"), r"distortion_model"),
    (lambda d: d.update(image_width=-5), r"image_width"),
])
def test_malformed_fields_are_named(tmp_path, edit, expected):
    data = yaml.safe_load(ROS_FILE)
    edit(data)
    with pytest.raises(CameraInfoError, match=expected):
        CameraInfo.load(write(tmp_path, yaml.safe_dump(data)))


def test_unreadable_or_non_mapping_files(tmp_path):
    with pytest.raises(CameraInfoError, match="cannot read"):
        CameraInfo.load(tmp_path / "absent.yaml")
    with pytest.raises(CameraInfoError, match="not valid YAML"):
        CameraInfo.load(write(tmp_path, "camera_matrix: [1, 2"))
    with pytest.raises(CameraInfoError, match="mapping"):
        CameraInfo.load(write(tmp_path, "- 1\n- 2\n"))


@pytest.mark.parametrize("yaw", [0.0, 0.7, -2.5])
def test_point_straight_below_lands_on_principal_point(yaw):
    cam = CameraInfo.from_ros(yaml.safe_load(ROS_FILE))
    mount = CameraPose.looking_down((1.2, -0.4), 2.8, yaw)
    for z in (0.0, 0.2, 1.5):
        np.testing.assert_allclose(project(np.array([[1.2, -0.4, z]]), cam, mount)[0], cam.K[:2, 2], atol=1e-9)


def test_world_x_right_and_y_up_in_the_image():
    world = load_world("stage2")
    cam, mount = default_camera(world), CameraPose.from_world(world)
    centre, east, north = project(np.array([[0, 0, 0], [0.5, 0, 0], [0, 0.5, 0]]), cam, mount)
    assert east[0] > centre[0] + 50 and abs(east[1] - centre[1]) < 1e-6
    assert north[1] < centre[1] - 50 and abs(north[0] - centre[0]) < 1e-6


def test_pinhole_projection_matches_similar_triangles():
    K = np.array([[700.0, 0, 639.5], [0, 700.0, 359.5], [0, 0, 1]])
    cam = CameraInfo(1280, 720, K, np.zeros(5))
    mount = CameraPose.looking_down((1.0, 2.0), 3.0)
    pts = np.array([[1.5, 2.3, 0.0], [0.2, 1.1, 0.25], [2.0, 2.0, 1.0]])
    depth = 3.0 - pts[:, 2]
    expected = np.column_stack([639.5 + 700 * (pts[:, 0] - 1.0) / depth, 359.5 - 700 * (pts[:, 1] - 2.0) / depth])
    np.testing.assert_allclose(project(pts, cam, mount), expected, atol=1e-9)


def test_points_behind_the_camera_are_nan():
    cam = default_camera(load_world("stage1"))
    px = project(np.array([[0, 0, 0], [0, 0, 3.5]]), cam, CameraPose.looking_down((0, 0), 2.8))
    assert np.all(np.isfinite(px[0])) and np.all(np.isnan(px[1]))


def test_undistort_inverts_projection_out_to_the_image_corners():
    cam = default_camera(load_world("stage3"), 1920, 1080)
    pixels = np.array([[0, 0], [1919, 1079], [0, 1079], [959.5, 539.5], [1500, 100], [37, 800]], float)
    rays = undistort_pixels(pixels, cam)
    assert np.all(np.isfinite(rays))
    back = cv2.projectPoints(np.column_stack([rays, np.ones(len(rays))]), np.zeros(3), np.zeros(3), cam.K, cam.D)[0]
    np.testing.assert_allclose(back.reshape(-1, 2), pixels, atol=1e-6)


def test_normalized_map_matches_the_exact_inverse():
    cam = default_camera(load_world("stage2"), 1280, 720)
    grid, valid = normalized_map(cam)
    assert grid.shape == (720, 1280, 2) and valid.all()
    rng = np.random.default_rng(0)
    px = np.column_stack([rng.integers(0, 1280, 200), rng.integers(0, 720, 200)])
    exact = undistort_pixels(px.astype(float), cam)
    error_px = np.abs(grid[px[:, 1], px[:, 0]] - exact).max() * cam.K[0, 0]  # in ideal-image pixels
    assert error_px < 0.02


def test_folded_lens_marks_the_corners_invalid():
    K = np.array([[500.0, 0, 639.5], [0, 500.0, 359.5], [0, 0, 1]])
    cam = CameraInfo(1280, 720, K, np.array([-0.4, 0, 0, 0, 0]))  # r_d peaks at r = 0.91: corners unreachable
    _, valid = normalized_map(cam)
    assert valid[360, 640] and not valid[0, 0] and not valid[719, 1279]
    assert np.all(np.isnan(undistort_pixels(np.array([[0.0, 0.0]]), cam)))


def test_default_camera_holds_the_arena_at_about_4_mm_per_pixel():
    world = load_world("stage3")  # 4 x 4 m, camera 2.8 m up
    cam = default_camera(world, 1920, 1080)
    assert cam.D[0] == -0.2 and cam.K[0, 2] == 959.5 and cam.K[1, 2] == 539.5
    assert 3.5 < 1000 * world.camera.height / cam.K[0, 0] < 4.5
    tops = np.array([[x, y, 0.25] for box in world.walls for x, y in box.corners()])
    px = project(tops, cam, CameraPose.from_world(world))
    assert np.all((px >= 0) & (px <= [1919, 1079]))
    assert np.ptp(px[:, 1]) > 0.85 * 1080  # the short side is filled
