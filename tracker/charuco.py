"""Camera intrinsics from views of a ChArUco board, written as a ROS camera_info file.

Each view's chessboard corners come from OpenCV's ``CharucoDetector`` and are then refined again with
``cv2.cornerSubPix``: OpenCV 4.12 returns ChArUco corners shifted by +0.5 px (opencv/opencv#25539, fixed
upstream by #28380), which would move the principal point by half a pixel; refining again is right with
either version, as cornerSubPix converges to the true saddle point.

A calibration is refused, with the reason, when the views cannot determine the camera: too few usable
views, boards that are never tilted (all views parallel to each other: the focal length trades off against
distance), intrinsics whose standard deviations stay large, or a reprojection error that says the board
flags or the images are wrong.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated

import cv2
import numpy as np
import yaml
from pydantic import Field, model_validator

from domain.camera import CameraInfo
from domain.config import FrozenConfig
from domain.markers import aruco_dictionary
from tracker.calibration import CalibrationError
from tracker.detector import to_gray

MIN_CORNERS = 6  # per view
MIN_TILT_SPREAD_DEG = 15.0  # board tilt must vary this much about both image axes
MAX_REL_STD_F = 0.02  # refuse when the focal length's standard deviation exceeds 2 %
MAX_REL_STD_C = 0.03  # ... or the principal point's exceeds 3 % of the image size


class CharucoBoardSpec(FrozenConfig):
    """A printed ChArUco board: (squares across, squares down), square and marker sides in metres."""

    squares: tuple[Annotated[int, Field(ge=3)], Annotated[int, Field(ge=3)]] = (7, 5)  # a board has 3 x 3 or more
    square_size: float = Field(0.04, gt=0)
    marker_size: float = Field(0.03, gt=0)
    dictionary: str = "DICT_5X5_100"

    @model_validator(mode="after")
    def _markers_fit(self) -> CharucoBoardSpec:
        if not self.marker_size < self.square_size:
            raise ValueError(f"marker size must be smaller than the square size, got marker {self.marker_size} m, "
                             f"square {self.square_size} m")
        markers = (self.squares[0] * self.squares[1]) // 2
        if aruco_dictionary(self.dictionary).bytesList.shape[0] < markers:
            raise ValueError(f"{self.dictionary} has fewer than the {markers} markers this board needs")
        return self

    def board(self) -> cv2.aruco.CharucoBoard:
        return cv2.aruco.CharucoBoard(self.squares, self.square_size, self.marker_size,
                                      aruco_dictionary(self.dictionary))


@dataclass(frozen=True, eq=False)
class BoardView:
    image_points: np.ndarray  # (N, 2) float32, refined chessboard corners
    object_points: np.ndarray  # (N, 3) float32, the same corners on the board, metres


def find_board(image: np.ndarray, spec: CharucoBoardSpec, detector: cv2.aruco.CharucoDetector | None = None) -> BoardView | None:
    """The board's corners in one image, or None when too few (or only collinear ones) are visible."""
    board = spec.board() if detector is None else detector.getBoard()
    detector = detector or cv2.aruco.CharucoDetector(board)
    gray = to_gray(image)
    corners, ids, _, _ = detector.detectBoard(gray)
    if ids is None or len(ids) < MIN_CORNERS:
        return None
    obj, _ = board.matchImagePoints(corners, ids)
    obj = obj.reshape(-1, 3).astype(np.float32)
    spread = np.linalg.svd(obj[:, :2] - obj[:, :2].mean(axis=0), compute_uv=False)
    if spread[1] < 0.5 * spec.square_size:  # all on (about) one row or column of the board
        return None
    board_area = cv2.contourArea(cv2.convexHull(np.ascontiguousarray(obj[:, :2])))
    px_per_square = spec.square_size * math.sqrt(cv2.contourArea(cv2.convexHull(corners.reshape(-1, 2))) / board_area)
    half = int(np.clip(round(0.1 * px_per_square), 2, 10))  # stays clear of the markers' edges
    criteria = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 50, 1e-3)
    refined = cv2.cornerSubPix(gray, corners.astype(np.float32), (half, half), (-1, -1), criteria)
    return BoardView(refined.reshape(-1, 2), obj)


@dataclass(frozen=True, eq=False)
class CameraCalibration:
    camera: CameraInfo
    rms_px: float  # reprojection RMS over every corner of every view used
    views: int  # views used
    skipped: int  # images where the board was not found well enough
    tilt_spread_deg: tuple[float, float]  # range of board tilt about the image x and y axes


def _tilts_deg(rvecs) -> np.ndarray:
    """Board tilt (about image x, about image y) of each view, degrees; (0, 0) when square-on."""
    normals = np.array([cv2.Rodrigues(r)[0][:, 2] for r in rvecs])
    depth = np.abs(normals[:, 2])
    return np.degrees(np.column_stack([np.arctan2(normals[:, 1], depth), np.arctan2(normals[:, 0], depth)]))


def calibrate_camera(images: Iterable[np.ndarray], spec: CharucoBoardSpec, *, min_views: int = 6,
                     max_views: int = 40, fix_k3: bool = True, max_rms: float = 1.0,
                     name: str = "camera") -> CameraCalibration:
    """Calibrate from images of the board (plumb-bob model; k3 fixed at 0 unless ``fix_k3`` is False)."""
    detector = cv2.aruco.CharucoDetector(spec.board())
    views, skipped, size = [], 0, None
    for image in images:
        here = (image.shape[1], image.shape[0])
        if size is not None and here != size:
            raise CalibrationError(f"the images differ in size ({size[0]}x{size[1]} and {here[0]}x{here[1]}): "
                                   f"calibrate one camera at one resolution")
        size = here
        view = find_board(image, spec, detector)
        if view is None:
            skipped += 1
        else:
            views.append(view)
    if size is None:
        raise CalibrationError("no images to calibrate from")
    if len(views) < min_views:
        raise CalibrationError(
            f"only {len(views)} of {len(views) + skipped} images show the board well enough (at least "
            f"{MIN_CORNERS} corners, not all in one row); need {min_views}. Check the board flags (squares "
            f"{spec.squares[0]}x{spec.squares[1]}, {spec.dictionary}) and show the whole board, sharp, in more views")
    if len(views) > max_views:
        views = [views[i] for i in np.linspace(0, len(views) - 1, max_views).round().astype(int)]
    flags = cv2.CALIB_FIX_K3 if fix_k3 else 0
    rms, K, D, rvecs, _, std, _, _ = cv2.calibrateCameraExtended(
        [v.object_points for v in views], [v.image_points for v in views], size, None, None, flags=flags)
    tilts = _tilts_deg(rvecs)
    spread = tuple(float(v) for v in tilts.max(axis=0) - tilts.min(axis=0))
    if min(spread) < MIN_TILT_SPREAD_DEG:
        raise CalibrationError(
            f"the board's tilt varies by only {spread[0]:.0f} deg up-down and {spread[1]:.0f} deg left-right "
            f"across the views; the focal length cannot be separated from the distance. Add views with the "
            f"board tilted 20-45 deg towards each side, top and bottom (need {MIN_TILT_SPREAD_DEG:.0f} deg each way)")
    _check_uncertainty(K, std.ravel(), size)
    if rms > max_rms:
        raise CalibrationError(
            f"reprojection RMS {rms:.2f} px exceeds {max_rms:g} px: wrong board flags (square/marker size "
            f"ratio, squares), motion blur or a board that is not flat")
    D5 = np.zeros(5)
    D5[: min(5, D.size)] = D.ravel()[:5]
    camera = CameraInfo(size[0], size[1], K, D5, name=name)
    return CameraCalibration(camera, float(rms), len(views), skipped, spread)


def _check_uncertainty(K: np.ndarray, std: np.ndarray, size: tuple[int, int]) -> None:
    fx, fy, cx, cy = std[:4]
    rel_f = max(fx / K[0, 0], fy / K[1, 1])
    rel_c = max(cx / size[0], cy / size[1])
    if rel_f > MAX_REL_STD_F or rel_c > MAX_REL_STD_C:
        raise CalibrationError(
            f"the views leave the camera poorly determined (focal length +-{100 * rel_f:.1f} %, principal point "
            f"+-{100 * rel_c:.1f} % of the image): add views that cover the image corners with the board tilted")


def write_camera_info(calibration: CameraCalibration, path: str | Path) -> None:
    """The ROS camera_info YAML, headed by a comment with the calibration's quality."""
    c = calibration
    header = (f"# arena tracker calibrate-camera: {c.views} views, reprojection RMS {c.rms_px:.3f} px, "
              f"board tilt range {c.tilt_spread_deg[0]:.0f} x {c.tilt_spread_deg[1]:.0f} deg\n")
    body = yaml.safe_dump(c.camera.to_ros(), sort_keys=False, default_flow_style=None)
    Path(path).write_text(header + body)
