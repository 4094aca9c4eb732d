"""Floor calibration: the homography from the world file's floor reference markers seen by a calibrated
camera (the camera's own calibration, from a ChArUco board, is :mod:`tracker.charuco`).

Every corner of every floor marker (``world.markers``, corner order of :meth:`domain.world.Marker.corners`) is
detected, refined from the marker's edge lines in undistorted pixels (:mod:`tracker.marker_edges`), taken
as the median over the frames, and paired with its floor position. The camera being calibrated, what is
fitted is its pose over the floor (6 degrees of freedom, see :func:`_rigid_homography`); the homography
built from that pose maps **undistorted pixels** (``cv2.undistortPoints(px, K, D, P=K)``) to floor metres
(world frame, z = 0). ``FloorCalibration.normalised_homography()`` is the same map for undistorted
normalised coordinates (what :class:`tracker.floor.FloorModel` takes). The residual is how far, in
millimetres, the homography puts each marker corner from where the world file says it is.

The file (``FloorCalibration.save``) is a ROS camera_info YAML plus the floor fields, so it carries the
camera model it was made with; see docs/design.md, "Calibration files".
"""

from __future__ import annotations

import logging
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Literal

import cv2
import numpy as np
import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from domain.camera import CameraInfo, CameraInfoError, undistort_pixels
from domain.markers import modules
from domain.world import World
from domain.yaml_file import read_yaml
from tracker.detector import to_gray
from tracker.marker_edges import refined_corners
from tracker.photo_detector import detect_markers

log = logging.getLogger(__name__)


class CalibrationError(ValueError):
    """The input cannot give a trustworthy calibration; the message says why and what to do."""


PIXEL_INPUT = "undistorted_pixels"


class _Matrix(BaseModel):
    rows: Literal[3]
    cols: Literal[3]
    data: Annotated[list[float], Field(min_length=9, max_length=9)]


class _FloorFields(BaseModel):
    """The fields a floor calibration adds to the camera_info layout (which ROS tools ignore)."""

    model_config = ConfigDict(allow_inf_nan=False)

    floor_homography: _Matrix
    floor_homography_input: Literal["undistorted_pixels"]
    world: str
    markers: list[int]
    residual_mm: dict[Literal["rms", "max"], float]
    frames: Annotated[int, Field(ge=1)] = 1


@dataclass(frozen=True, eq=False)
class FloorCalibration:
    homography: np.ndarray  # (3, 3) undistorted pixel [u, v, 1] -> floor [x, y, 1] metres
    camera: CameraInfo  # the model the pixels were undistorted with
    world: str
    markers: tuple[int, ...]
    residual_rms_mm: float
    residual_max_mm: float
    frames: int = 1

    def normalised_homography(self, camera: CameraInfo | None = None) -> np.ndarray:
        """Undistorted normalised coordinates (``cv2.undistortPoints(px, K, D)``) -> floor metres; given the
        ``camera`` model in use, first checks that it is the one this calibration was made with."""
        if camera is not None:
            self.check_camera(camera)
        H = self.homography @ self.camera.K
        return H / H[2, 2]

    def pixel_to_floor(self, px: np.ndarray) -> np.ndarray:
        """Raw (distorted) pixels (N, 2) -> floor points (N, 2) in metres."""
        return cv2.perspectiveTransform(undistorted_pixels(px, self.camera)[None], self.homography)[0]

    def check_camera(self, camera: CameraInfo) -> None:
        """Raise when ``camera`` is not the model this floor calibration was made with."""
        same = (camera.width, camera.height) == (self.camera.width, self.camera.height) and \
            np.allclose(camera.K, self.camera.K, rtol=1e-6) and np.allclose(camera.D, self.camera.D, atol=1e-9)
        if not same:
            raise CalibrationError("the floor calibration was made with another camera model (size, K or D "
                                   "differ): run `arena tracker calibrate-arena` again with this camera file")

    def save(self, path: str | Path) -> None:
        fields = {
            "floor_homography": {"rows": 3, "cols": 3, "data": [float(v) for v in self.homography.ravel()]},
            "floor_homography_input": PIXEL_INPUT,
            "world": self.world,
            "markers": [int(m) for m in self.markers],
            "residual_mm": {"rms": round(self.residual_rms_mm, 3), "max": round(self.residual_max_mm, 3)},
            "frames": self.frames,
        }
        header = (f"# arena tracker calibrate-arena: world {self.world}, markers {list(self.markers)}, residual "
                  f"RMS {self.residual_rms_mm:.1f} mm (max {self.residual_max_mm:.1f} mm).\n"
                  f"# floor_homography maps undistorted pixels (cv2.undistortPoints(px, K, D, P=K) with this "
                  f"file's camera_matrix and distortion_coefficients) to floor metres.\n")
        body = yaml.safe_dump({**fields, **self.camera.to_ros()}, sort_keys=False, default_flow_style=None)
        Path(path).write_text(header + body)

    @classmethod
    def load(cls, path: str | Path) -> FloorCalibration:
        data = read_yaml(path, CalibrationError)
        try:
            camera = CameraInfo.from_ros(data, source=str(path))
            f = _FloorFields.model_validate(data)
        except CameraInfoError as exc:
            raise CalibrationError(str(exc).replace("camera_info file", "floor calibration file")) from None
        except ValidationError as exc:
            lines = [f"{path}: invalid floor calibration file"]
            lines += [f"  field '{'.'.join(str(p) for p in e['loc'])}': {e['msg']}" for e in exc.errors()]
            raise CalibrationError("\n".join(lines)) from None
        H = np.asarray(f.floor_homography.data, dtype=np.float64).reshape(3, 3)
        if not np.linalg.cond(H) < 1e10 or H[2, 2] == 0:
            raise CalibrationError(f"{path}: field 'floor_homography': the matrix is singular")
        return cls(H / H[2, 2], camera, f.world, tuple(f.markers), f.residual_mm.get("rms", float("nan")),
                   f.residual_mm.get("max", float("nan")), f.frames)


def load_floor(path: str | Path) -> FloorCalibration:
    """Read a floor calibration file written by ``arena tracker calibrate-arena``."""
    return FloorCalibration.load(path)


def undistorted_pixels(px: np.ndarray, camera: CameraInfo) -> np.ndarray:
    """Raw pixels (N, 2) -> undistorted pixels (N, 2) of the same camera matrix; raises off the lens model."""
    xy = undistort_pixels(np.asarray(px, dtype=np.float64).reshape(-1, 2), camera)
    if not np.all(np.isfinite(xy)):
        raise CalibrationError("a marker lies where the camera's distortion model cannot be inverted "
                               "(image corner of a wide lens): check the camera calibration")
    return xy @ camera.K[:2, :2].T + camera.K[:2, 2]


def _observe(frames: Iterable[np.ndarray], world: World, camera: CameraInfo, params) -> tuple[dict[int, np.ndarray], int]:
    """Median undistorted corners (4, 2) of each world marker over the frames it was seen in; the frame count."""
    wanted = {m.id for m in world.markers.items}
    cells = modules(world.markers.dictionary)
    seen: dict[int, list[np.ndarray]] = {}
    count = 0
    for k, image in enumerate(frames):
        if (image.shape[1], image.shape[0]) != (camera.width, camera.height):
            raise CalibrationError(f"frame {k} is {image.shape[1]}x{image.shape[0]} but the camera model is "
                                   f"{camera.width}x{camera.height}: use the camera file of this camera and resolution")
        count += 1
        corners, ids = detect_markers(image, world.markers.dictionary, params)
        ids_here = ids.tolist()
        for marker_id in sorted(set(ids_here) & wanted):
            copies = ids_here.count(marker_id)
            if copies > 1:
                raise CalibrationError(f"marker {marker_id} appears {copies} times in frame {k}: the floor "
                                       f"markers must be unique; cover or remove the extra copies")
            quad = corners[ids_here.index(marker_id)]
            fine = refined_corners(to_gray(image), quad, cells, camera)
            seen.setdefault(marker_id, []).append(undistorted_pixels(quad, camera) if fine is None else fine)
        stray = sorted(set(ids_here) - wanted)
        if stray and k == 0:
            log.info("ignoring markers %s: not floor markers of world %s", stray, world.name)
    if count == 0:
        raise CalibrationError("the source gave no frames")
    return {i: np.median(np.stack(c), axis=0) for i, c in seen.items()}, count


def _rigid_homography(src_px: np.ndarray, floor: np.ndarray, K: np.ndarray) -> np.ndarray:
    """Undistorted-pixel -> floor homography of the camera pose that best fits the corners.

    With the camera calibrated, the floor is a rigid plane in front of it: 6 unknowns, not a general
    homography's 8. The 2 spare degrees of freedom would absorb a misplaced marker (with 4 markers,
    almost entirely), so the pose is fitted (IPPE, refined by Levenberg-Marquardt) and the homography
    built from it; the residual then shows any disagreement between the world file and the image."""
    obj = np.column_stack([floor, np.zeros(len(floor))]).astype(np.float64)
    img = src_px.astype(np.float64).reshape(-1, 1, 2)
    ok, rvec, tvec = cv2.solvePnP(obj, img, K, None, flags=cv2.SOLVEPNP_IPPE)
    if not ok:
        raise CalibrationError("no camera pose fits the marker corners (degenerate layout)")
    rvec, tvec = cv2.solvePnPRefineLM(obj, img, K, None, rvec, tvec)
    R = cv2.Rodrigues(rvec)[0]
    if (-R.T @ tvec.ravel())[2] <= 0:
        raise CalibrationError("the best fit puts the camera below the floor: are the marker positions mirrored "
                               "(world x right, y up, seen from above)?")
    H = np.linalg.inv(K @ np.column_stack([R[:, 0], R[:, 1], tvec.ravel()]))
    return H / H[2, 2]


def calibrate_floor(frames: np.ndarray | Iterable[np.ndarray], world: World, camera: CameraInfo, *,
                    max_residual_mm: float = 10.0, params=None) -> FloorCalibration:
    """Fit the floor homography to ``world``'s floor markers in one image or several frames (every marker
    must be seen in at least one); ``params`` are the marker detector's (default: tuned)."""
    if isinstance(frames, np.ndarray):
        frames = [frames]
    ms = world.markers
    centres = np.array([m.center for m in ms.items]).reshape(-1, 2)
    if len(ms.items) < 3 or np.linalg.svd(centres - centres.mean(axis=0), compute_uv=False)[1] < 2 * ms.size:
        raise CalibrationError(f"world {world.name} lists {len(ms.items)} floor markers; at least 3, not on one "
                               f"line, are needed to fix the floor across the arena (world file field 'markers.items')")
    observed, count = _observe(frames, world, camera, params)
    missing = [m.id for m in ms.items if m.id not in observed]
    if missing:
        found = sorted(observed) or "none"
        raise CalibrationError(
            f"floor markers {missing} of world {world.name} not found (found: {found}); check they are in "
            f"view, uncovered and lit, and printed from {ms.dictionary}")
    src = np.concatenate([observed[m.id] for m in ms.items])
    dst = np.concatenate([m.corners(ms.size) for m in ms.items])
    H = _rigid_homography(src, dst, camera.K)
    errors_mm = 1000 * np.linalg.norm(cv2.perspectiveTransform(src[None], H)[0] - dst, axis=1)
    rms, worst = float(np.sqrt(np.mean(errors_mm ** 2))), float(errors_mm.max())
    if rms > max_residual_mm:
        per_marker = errors_mm.reshape(-1, 4).mean(axis=1)
        bad = ms.items[int(per_marker.argmax())]
        raise CalibrationError(
            f"residual RMS {rms:.1f} mm (max {worst:.1f} mm) exceeds {max_residual_mm:g} mm; marker {bad.id} is "
            f"off by {per_marker.max():.1f} mm on average: check its center/yaw_deg in the world file, the "
            f"marker size ({ms.size} m), that it lies flat, and the camera model")
    return FloorCalibration(H / H[2, 2], camera, world.name, tuple(m.id for m in ms.items), rms, worst, count)
