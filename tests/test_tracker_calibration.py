"""Camera calibration from rendered ChArUco views, and floor calibration from the simulator's overhead frames.

ChArUco views are rendered here with a known camera: each output pixel is undistorted (the lens model),
its ray is intersected with the board plane at a known pose, and the anti-aliased board image is sampled
there (``cv2.remap``), so every board corner lands exactly at ``cv2.projectPoints`` of its 3D position.
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest
import yaml

from arena.cli import main
from domain.camera import CameraInfo, project
from domain.world import load_world, parse_world
from sim.render import OverheadRenderer, RenderOptions
from tracker.calibration import CalibrationError, FloorCalibration, calibrate_floor, load_floor
from tracker.charuco import CharucoBoardSpec, calibrate_camera, find_board, write_camera_info

W, H = 640, 480
K_TRUE = np.array([[520.0, 0.0, 321.5], [0.0, 518.0, 238.0], [0.0, 0.0, 1.0]])
D_TRUE = np.array([-0.25, 0.08, 0.001, -0.0005, 0.0])
SPEC = CharucoBoardSpec(squares=(7, 5), square_size=0.04, marker_size=0.03, dictionary="DICT_5X5_100")
TEXELS_PER_M = 4000
# (tilt about x deg, tilt about y deg, distance m, board centre offset x, y m)
TILTED = [(0, 0, 0.5, 0, 0), (30, 0, 0.5, 0, 0), (-30, 0, 0.5, 0, 0), (0, 30, 0.5, 0, 0), (0, -30, 0.5, 0, 0),
          (25, 25, 0.45, 0, 0), (-25, 25, 0.45, 0, 0), (25, -25, 0.45, 0, 0), (-25, -25, 0.45, 0, 0),
          (0, 0, 0.35, 0.1, 0.07), (0, 0, 0.35, -0.1, -0.07), (20, -20, 0.4, 0.1, -0.07), (-20, 20, 0.4, -0.1, 0.07)]
SQUARE_ON = [(0, 0, d, x, y) for d, x, y in [(0.5, 0, 0), (0.45, 0.03, 0.02), (0.55, -0.03, 0.01), (0.4, 0, 0),
                                              (0.6, 0, 0), (0.5, -0.05, 0), (0.5, 0.05, 0), (0.35, 0.08, 0.05)]]


class BoardCamera:
    """Renders the board as the camera (K_TRUE, D_TRUE) sees it at a given pose."""

    def __init__(self) -> None:
        cols, rows = SPEC.squares
        board = cv2.aruco.CharucoBoard(SPEC.squares, SPEC.square_size, SPEC.marker_size,
                                       cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_5X5_100))
        self.board = board
        size = (round(cols * SPEC.square_size * TEXELS_PER_M), round(rows * SPEC.square_size * TEXELS_PER_M))
        self.margin = round(0.02 * TEXELS_PER_M)
        texture = cv2.copyMakeBorder(board.generateImage(size, marginSize=0), *[self.margin] * 4,
                                     cv2.BORDER_CONSTANT, value=255)
        self.texture = cv2.GaussianBlur(texture, (0, 0), 2.0)  # ~half the minification: no aliasing
        grid = np.stack(np.meshgrid(np.arange(W, dtype=np.float64), np.arange(H, dtype=np.float64)), -1)
        criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 40, 1e-10)
        normalized = cv2.undistortPointsIter(grid.reshape(-1, 1, 2), K_TRUE, D_TRUE, None, None, criteria)
        self.rays = np.concatenate([normalized.reshape(H, W, 2), np.ones((H, W, 1))], axis=-1)

    @staticmethod
    def pose(tilt_x: float, tilt_y: float, distance: float, dx: float = 0.0, dy: float = 0.0):
        R = cv2.Rodrigues(np.radians([tilt_x, tilt_y, 0.0]))[0]
        centre = np.array([SPEC.squares[0], SPEC.squares[1], 0.0]) * SPEC.square_size / 2
        return R, np.array([dx, dy, distance]) - R @ centre

    def view(self, R: np.ndarray, t: np.ndarray) -> np.ndarray:
        to_board = np.linalg.inv(np.column_stack([R[:, 0], R[:, 1], t]))  # normalised image -> board plane
        p = self.rays @ to_board.T
        xy = p[..., :2] / p[..., 2:3] * TEXELS_PER_M + self.margin - 0.5
        return cv2.remap(self.texture, xy[..., 0].astype(np.float32), xy[..., 1].astype(np.float32),
                         cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=110)

    def views(self, poses) -> list[np.ndarray]:
        return [self.view(*self.pose(*p)) for p in poses]


@pytest.fixture(scope="module")
def board_camera() -> BoardCamera:
    return BoardCamera()


@pytest.fixture(scope="module")
def tilted_views(board_camera) -> list[np.ndarray]:
    return board_camera.views(TILTED)


def test_board_corners_have_no_half_pixel_bias(board_camera):
    R, t = board_camera.pose(25, -20, 0.45)
    view = find_board(board_camera.view(R, t), SPEC)
    truth = cv2.projectPoints(view.object_points.astype(np.float64), cv2.Rodrigues(R)[0], t, K_TRUE, D_TRUE)[0]
    error = view.image_points - truth.reshape(-1, 2)
    assert len(error) == 24
    assert np.all(np.abs(error.mean(axis=0)) < 0.05), "OpenCV <= 4.12 shifts ChArUco corners by +0.5 px"
    assert np.sqrt(np.mean(np.sum(error ** 2, axis=1))) < 0.15


def test_calibration_recovers_the_camera_and_writes_camera_info(tilted_views, tmp_path):
    result = calibrate_camera(tilted_views, SPEC)
    K, D = result.camera.K, result.camera.D
    assert result.views == len(TILTED) and result.skipped == 0
    assert result.rms_px < 0.15
    assert K[0, 0] == pytest.approx(520.0, rel=0.005) and K[1, 1] == pytest.approx(518.0, rel=0.005)
    assert K[0, 2] == pytest.approx(321.5, abs=1.5) and K[1, 2] == pytest.approx(238.0, abs=1.5)
    assert D[0] == pytest.approx(-0.25, abs=0.01) and D[4] == 0.0  # k3 fixed by default
    assert (result.camera.width, result.camera.height) == (W, H)
    path = tmp_path / "camera.yaml"
    write_camera_info(result, path)
    assert f"reprojection RMS {result.rms_px:.3f} px" in path.read_text().splitlines()[0]
    loaded = CameraInfo.load(path)
    assert np.allclose(loaded.K, K) and np.allclose(loaded.D, D) and loaded.width == W


def test_too_few_views_are_refused(tilted_views):
    with pytest.raises(CalibrationError, match=r"only 3 of 3 images show the board.*need 6"):
        calibrate_camera(tilted_views[:3], SPEC)


def test_views_without_tilt_are_refused(board_camera):
    with pytest.raises(CalibrationError, match=r"tilt varies by only \d+ deg.*focal length"):
        calibrate_camera(board_camera.views(SQUARE_ON), SPEC)


def test_views_of_a_small_centred_board_are_refused(board_camera):
    far = [(20, 0, 1.2, 0, 0), (-20, 0, 1.2, 0, 0), (0, 20, 1.2, 0, 0), (0, -20, 1.2, 0, 0), (15, 15, 1.2, 0, 0),
           (-15, -15, 1.2, 0, 0)]  # tilted enough, but the board fills a tenth of the image: fx comes out 12 % off
    with pytest.raises(CalibrationError, match=r"poorly determined \(focal length \+-\d\.\d %"):
        calibrate_camera(board_camera.views(far), SPEC)


def test_images_without_the_board_or_of_mixed_size_are_refused(tilted_views):
    blank = [np.full((H, W), 128, np.uint8)] * 8
    with pytest.raises(CalibrationError, match=r"only 0 of 8 images"):
        calibrate_camera(blank, SPEC)
    with pytest.raises(CalibrationError, match=r"differ in size"):
        calibrate_camera([tilted_views[0], cv2.resize(tilted_views[1], (320, 240))], SPEC)
    with pytest.raises(ValueError, match=r"smaller than the square size"):
        CharucoBoardSpec(squares=(7, 5), square_size=0.04, marker_size=0.05)


def test_calibrate_camera_command(tilted_views, tmp_path, capsys):
    folder = tmp_path / "views"
    folder.mkdir()
    for i, image in enumerate(tilted_views):
        cv2.imwrite(str(folder / f"view{i}.png"), image)
    out = tmp_path / "cam.yaml"
    assert main(["tracker", "calibrate-camera", str(folder), "-o", str(out), "--squares", "7x5",
                 "--square-size", "0.04", "--marker-size", "0.03", "--dictionary", "DICT_5X5_100"]) == 0
    assert "reprojection RMS" in capsys.readouterr().out
    assert CameraInfo.load(out).K[0, 0] == pytest.approx(520.0, rel=0.005)
    assert main(["tracker", "calibrate-camera", str(folder), "-o", str(out), "--dictionary", "DICT_4X4_50"]) == 2
    assert "show the board well enough" in capsys.readouterr().err


# --- floor -------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def overhead():
    renderer = OverheadRenderer("stage2", options=RenderOptions(noise_sigma=3.0), seed=4)
    return renderer, [renderer.render([])[0] for _ in range(3)]


def _floor_grid(world) -> np.ndarray:
    b = world.bounds
    return np.stack(np.meshgrid(np.linspace(b.xmin, b.xmax, 9), np.linspace(b.ymin, b.ymax, 9)), -1).reshape(-1, 2)


def test_floor_calibration_maps_pixels_to_the_floor_within_a_millimetre_or_two(overhead):
    renderer, frames = overhead
    cal = calibrate_floor(frames, renderer.world, renderer.camera)
    assert cal.markers == (100, 101, 102, 103) and cal.frames == 3
    assert cal.residual_rms_mm < 3.0 and cal.residual_max_mm < 6.0
    floor = _floor_grid(renderer.world)
    px = project(np.column_stack([floor, np.zeros(len(floor))]), renderer.camera, renderer.mount)
    assert np.max(np.linalg.norm(cal.pixel_to_floor(px) - floor, axis=1)) < 0.002
    # The normalised homography is the tracker's FloorModel input: it must recover the camera mount.
    from tracker.floor import FloorModel

    model = FloorModel(renderer.camera.K, renderer.camera.D, cal.normalised_homography(renderer.camera))
    assert np.linalg.norm(model.center - renderer.mount.position) < 0.01
    assert np.max(np.linalg.norm(model.image_to_plane(px) - floor, axis=1)) < 0.002


def test_floor_file_round_trip_and_bad_files(overhead, tmp_path):
    renderer, frames = overhead
    cal = calibrate_floor(frames[0], renderer.world, renderer.camera)
    path = tmp_path / "floor.yaml"
    cal.save(path)
    loaded = load_floor(path)
    assert np.allclose(loaded.homography, cal.homography) and loaded.world == "stage2"
    assert np.allclose(loaded.normalised_homography(renderer.camera), cal.normalised_homography())
    camera = renderer.camera
    other = CameraInfo(camera.width, camera.height, camera.K * [[1.01], [1.01], [1]], camera.D)
    with pytest.raises(CalibrationError, match="another camera model"):
        loaded.normalised_homography(other)
    data = yaml.safe_load(path.read_text())
    for field in ("floor_homography", "camera_matrix"):
        broken = {k: v for k, v in data.items() if k != field}
        bad = tmp_path / f"no_{field}.yaml"
        bad.write_text(yaml.safe_dump(broken))
        with pytest.raises(CalibrationError, match=f"field '{field}'"):
            FloorCalibration.load(bad)


def _world_with(markers: list[dict]):
    data = yaml.safe_load(open(load_world("stage2").source).read())
    data["markers"]["items"] = markers
    return parse_world(data, "test-world")


def test_missing_duplicated_and_misplaced_markers_are_refused(overhead):
    renderer, frames = overhead
    world, cam, frame = renderer.world, renderer.camera, frames[0]
    items = [m.model_dump() for m in world.markers.items]
    with pytest.raises(CalibrationError, match=r"floor markers \[104\] of world stage2 not found"):
        calibrate_floor(frame, _world_with(items + [{"id": 104, "center": [0.0, 1.6]}]), cam)
    corners = renderer.render([])[1].floor_markers[0].corners_px  # marker 100
    (x0, y0), (x1, y1) = np.floor(corners.min(axis=0)).astype(int) - 6, np.ceil(corners.max(axis=0)).astype(int) + 6
    twice = frame.copy()
    twice[300:300 + y1 - y0, 600:600 + x1 - x0] = frame[y0:y1, x0:x1]  # a second copy mid-floor
    with pytest.raises(CalibrationError, match=r"marker 100 appears 2 times in frame 0"):
        calibrate_floor(twice, world, cam)
    moved = [dict(m, center=[m["center"][0] + 0.1, m["center"][1]]) if m["id"] == 102 else m for m in items]
    with pytest.raises(CalibrationError, match=r"residual RMS .* exceeds 10 mm; marker 102"):
        calibrate_floor(frame, _world_with(moved), cam)
    with pytest.raises(CalibrationError, match=r"frame 0 is 640x360 but the camera model is 1280x720"):
        calibrate_floor(cv2.resize(frame, (640, 360)), world, cam)
    in_a_row = [{"id": 100 + i, "center": [-1.5 + i, -1.6]} for i in range(4)]
    with pytest.raises(CalibrationError, match=r"not on one line"):
        calibrate_floor(frame, _world_with(in_a_row), cam)


def test_calibrate_arena_command(overhead, tmp_path, capsys):
    renderer, frames = overhead
    image, cam_file, out = tmp_path / "arena.png", tmp_path / "camera.yaml", tmp_path / "floor.yaml"
    cv2.imwrite(str(image), frames[0])
    renderer.camera.save(cam_file)
    assert main(["tracker", "calibrate-arena", str(image), "--camera", str(cam_file), "--world", "stage2",
                 "-o", str(out)]) == 0
    assert "residual RMS" in capsys.readouterr().out
    assert load_floor(out).residual_rms_mm < 3.0
    small = CameraInfo(640, 360, renderer.camera.K / [[2], [2], [1]], renderer.camera.D)
    small.save(cam_file)
    assert main(["tracker", "calibrate-arena", str(image), "--camera", str(cam_file), "--world", "stage2",
                 "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert "no usable frame" in err and "is 1280x720, expected 640x360" in err
