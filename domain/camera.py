"""The overhead camera: intrinsics in ROS camera_info files, extrinsics, and projection with distortion.

Intrinsics follow OpenCV and ROS: pinhole ``K`` plus plumb-bob distortion ``D = (k1, k2, p1, p2, k3)``, pixel
centres at integer coordinates. ``CameraInfo.load`` / ``save`` read and write the YAML layout of ROS
``camera_calibration_parsers``, so a calibration made with ROS tools drops straight in. The camera frame is
OpenCV's (z forward, x right, y down in the image); :meth:`CameraPose.looking_down` mounts it so that world
x appears to the right and world y up in the image.

This is the camera model every part shares: the tracker calibrates and undistorts with it, the simulator
renders through it (the renderer's per-pixel inverse lens map, ``sim.scene.normalized_map``, is the
simulator's own).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Annotated, Literal

import cv2
import numpy as np
import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from domain.world import World
from domain.yaml_file import read_yaml


class CameraInfoError(ValueError):
    """A camera_info file could not be read or does not describe a plumb-bob pinhole camera."""


class _Matrix(BaseModel):
    model_config = ConfigDict(extra="forbid")

    rows: Annotated[int, Field(gt=0)]
    cols: Annotated[int, Field(gt=0)]
    data: list[float]

    @model_validator(mode="after")
    def _sized(self) -> _Matrix:
        if len(self.data) != self.rows * self.cols:
            raise ValueError(f"expected rows * cols = {self.rows * self.cols} values in data, got {len(self.data)}")
        return self

    def array(self, shape: tuple[int, int], name: str) -> np.ndarray:
        if (self.rows, self.cols) != shape:
            raise ValueError(f"field '{name}': expected {shape[0]} x {shape[1]}, got {self.rows} x {self.cols}")
        return np.asarray(self.data, dtype=np.float64).reshape(shape)


class _CameraInfoFile(BaseModel):
    """The ROS camera_info YAML layout; unknown keys are ignored as ROS tools do."""

    image_width: Annotated[int, Field(gt=0)]
    image_height: Annotated[int, Field(gt=0)]
    camera_name: str = "camera"
    camera_matrix: _Matrix
    distortion_model: Literal["plumb_bob"]
    distortion_coefficients: _Matrix
    rectification_matrix: _Matrix | None = None
    projection_matrix: _Matrix | None = None


def _ros_matrix(a: np.ndarray) -> dict:
    return {"rows": a.shape[0], "cols": a.shape[1], "data": [float(v) for v in a.ravel()]}


@dataclass(frozen=True, eq=False)
class CameraInfo:
    """Intrinsics of one camera: image size, ``K`` (3, 3), ``D`` (5,), plus ROS's ``R`` and ``P``."""

    width: int
    height: int
    K: np.ndarray
    D: np.ndarray
    name: str = "camera"
    R: np.ndarray = field(default_factory=lambda: np.eye(3))
    P: np.ndarray | None = None  # default [K | 0], a monocular camera

    def __post_init__(self) -> None:
        if self.width <= 0 or self.height <= 0:
            raise ValueError(f"image size must be positive, got {self.width} x {self.height}")
        for name, shape in (("K", (3, 3)), ("D", (5,)), ("R", (3, 3))):
            value = np.asarray(getattr(self, name), dtype=np.float64)
            if value.shape != shape:
                raise ValueError(f"{name} must have shape {shape}, got {value.shape}")
            object.__setattr__(self, name, value)
        P = np.hstack([self.K, np.zeros((3, 1))]) if self.P is None else np.asarray(self.P, dtype=np.float64)
        if P.shape != (3, 4):
            raise ValueError(f"P must have shape (3, 4), got {P.shape}")
        object.__setattr__(self, "P", P)

    @classmethod
    def from_ros(cls, data: object, source: str = "<memory>") -> CameraInfo:
        """Validate a decoded camera_info mapping; errors name ``source`` and the offending field."""
        if not isinstance(data, dict):
            raise CameraInfoError(f"{source}: expected a mapping at the top level, got {type(data).__name__}")
        try:
            f = _CameraInfoFile.model_validate(data)
            K = f.camera_matrix.array((3, 3), "camera_matrix")
            D = f.distortion_coefficients.array((1, 5), "distortion_coefficients").ravel()
            R = f.rectification_matrix.array((3, 3), "rectification_matrix") if f.rectification_matrix else np.eye(3)
            P = f.projection_matrix.array((3, 4), "projection_matrix") if f.projection_matrix else None
        except ValidationError as exc:
            lines = [f"{source}: invalid camera_info file"]
            for err in exc.errors():
                path = ".".join(str(p) for p in err["loc"]) or "<root>"
                lines.append(f"  field '{path}': {err['msg']}")
            raise CameraInfoError("\n".join(lines)) from None
        except ValueError as exc:
            raise CameraInfoError(f"{source}: invalid camera_info file\n  {exc}") from None
        return cls(f.image_width, f.image_height, K, D, f.camera_name, R, P)

    @classmethod
    def load(cls, path: str | Path) -> CameraInfo:
        return cls.from_ros(read_yaml(path, CameraInfoError), source=str(path))

    def to_ros(self) -> dict:
        """The ROS camera_info YAML mapping, keys in ROS's order."""
        return {
            "image_width": int(self.width),
            "image_height": int(self.height),
            "camera_name": self.name,
            "camera_matrix": _ros_matrix(self.K),
            "distortion_model": "plumb_bob",
            "distortion_coefficients": _ros_matrix(self.D.reshape(1, 5)),
            "rectification_matrix": _ros_matrix(self.R),
            "projection_matrix": _ros_matrix(self.P),
        }

    def save(self, path: str | Path) -> None:
        Path(path).write_text(yaml.safe_dump(self.to_ros(), sort_keys=False, default_flow_style=None))


@dataclass(frozen=True, eq=False)
class CameraPose:
    """World-to-camera extrinsics: ``x_camera = R @ x_world + t``."""

    R: np.ndarray
    t: np.ndarray

    def __post_init__(self) -> None:
        object.__setattr__(self, "R", np.asarray(self.R, dtype=np.float64).reshape(3, 3))
        object.__setattr__(self, "t", np.asarray(self.t, dtype=np.float64).reshape(3))

    @classmethod
    def looking_down(cls, center_xy, height: float, yaw: float = 0.0) -> CameraPose:
        """A camera ``height`` metres above ``center_xy`` looking straight down. ``yaw`` (radians,
        counter-clockwise) turns the image: at 0, world x points right and world y up in the image."""
        if height <= 0:
            raise ValueError(f"camera height must be positive, got {height}")
        c, s = math.cos(yaw), math.sin(yaw)
        R = np.array([[c, s, 0.0], [s, -c, 0.0], [0.0, 0.0, -1.0]])  # rows: camera x, y, z in world axes
        position = np.array([center_xy[0], center_xy[1], height], dtype=np.float64)
        return cls(R, -R @ position)

    @classmethod
    def from_world(cls, world: World) -> CameraPose:
        """The mount the world file describes (``camera: height, center, yaw_deg``)."""
        return cls.looking_down(world.camera_center, world.camera.height, math.radians(world.camera.yaw_deg))

    @property
    def position(self) -> np.ndarray:
        """The camera centre in world coordinates."""
        return -self.R.T @ self.t

    @cached_property
    def rvec(self) -> np.ndarray:
        """``R`` as a Rodrigues vector, computed once: every projection needs it."""
        return cv2.Rodrigues(self.R)[0].ravel()


def project(points_world, cam: CameraInfo, mount: CameraPose) -> np.ndarray:
    """World points (N, 3) to distorted pixels (N, 2) via ``cv2.projectPoints``; NaN behind the camera."""
    pts = np.asarray(points_world, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise ValueError(f"expected points of shape (N, 3), got {pts.shape}")
    if len(pts) == 0:
        return np.zeros((0, 2))
    px = cv2.projectPoints(pts, mount.rvec, mount.t, cam.K, cam.D)[0].reshape(-1, 2)
    px[pts @ mount.R[2] + mount.t[2] <= 0] = np.nan
    return px


def undistort_pixels(pixels, cam: CameraInfo, iterations: int = 30) -> np.ndarray:
    """Distorted pixels (N, 2) to ideal normalized coordinates (N, 2); NaN where the lens model folds over.

    Newton's method on the plumb-bob model, because the fixed-point iteration of ``cv2.undistortPoints``
    does not converge near the corners of a wide-angle image."""
    px = np.asarray(pixels, dtype=np.float64).reshape(-1, 2)
    xd = (px[:, 0] - cam.K[0, 2] - cam.K[0, 1] / cam.K[1, 1] * (px[:, 1] - cam.K[1, 2])) / cam.K[0, 0]
    yd = (px[:, 1] - cam.K[1, 2]) / cam.K[1, 1]
    k1, k2, p1, p2, k3 = cam.D
    x, y = xd.copy(), yd.copy()
    for _ in range(iterations):
        r2 = x * x + y * y
        radial = 1 + r2 * (k1 + r2 * (k2 + r2 * k3))
        dradial = k1 + r2 * (2 * k2 + 3 * k3 * r2)  # d radial / d r2
        ex = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x) - xd
        ey = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y - yd
        a = radial + 2 * x * x * dradial + 2 * p1 * y + 6 * p2 * x
        b = 2 * x * y * dradial + 2 * p1 * x + 2 * p2 * y
        d = radial + 2 * y * y * dradial + 6 * p1 * y + 2 * p2 * x
        det = a * d - b * b
        with np.errstate(all="ignore"):
            x, y = x - (d * ex - b * ey) / det, y - (a * ey - b * ex) / det
        if np.all(np.abs(ex) + np.abs(ey) < 1e-13):
            break
    with np.errstate(invalid="ignore"):
        ok = (np.abs(ex) + np.abs(ey) < 1e-9) & (radial > 0) & (det > 0)
    out = np.column_stack([x, y])
    out[~ok] = np.nan
    return out


def default_camera(
    world: World,
    width: int = 1280,
    height: int = 720,
    k1: float = -0.2,
    k2: float = 0.02,
    mount: CameraPose | None = None,
    object_height: float = 0.25,
    margin: float = 0.02,
) -> CameraInfo:
    """A wide-angle camera whose image just holds the whole arena, walls' tops included.

    The focal length is the largest that keeps every wall and cylinder (at ``object_height``) inside the
    image with ``margin`` (a fraction of the short side) to spare. ``k2`` defaults to a small positive value
    so that the barrel distortion stays monotonic out to the image corners, as a real lens's does."""
    mount = mount or CameraPose.from_world(world)
    b = world.bounds
    outlines = [np.array([[b.xmin, b.ymin], [b.xmax, b.ymin], [b.xmax, b.ymax], [b.xmin, b.ymax]])]
    outlines += [box.corners() for box in world.walls]
    angles = np.linspace(0, 2 * math.pi, 64, endpoint=False)
    outlines += [np.column_stack([x + r * np.cos(angles), y + r * np.sin(angles)]) for x, y, r in world.circles]
    # Barrel distortion pulls corners in more than edge midpoints, so sample along every edge.
    s = np.linspace(0, 1, 33)[:, None, None]
    floor = np.concatenate([(o + s * (np.roll(o, -1, axis=0) - o)).reshape(-1, 2) for o in outlines])
    pts = np.concatenate([np.column_stack([floor, np.full(len(floor), z)]) for z in (0.0, object_height)])
    unit = CameraInfo(width, height, np.eye(3), np.array([k1, k2, 0.0, 0.0, 0.0]))
    xd = np.abs(project(pts, unit, mount))
    if not np.all(np.isfinite(xd)):
        raise ValueError("part of the arena is behind the camera; check the world's camera mount")
    spare = margin * min(width, height)
    f = float(np.min(np.minimum((width / 2 - spare) / np.maximum(xd[:, 0], 1e-9),
                                (height / 2 - spare) / np.maximum(xd[:, 1], 1e-9))))
    K = np.array([[f, 0.0, (width - 1) / 2], [0.0, f, (height - 1) / 2], [0.0, 0.0, 1.0]])
    return CameraInfo(width, height, K, unit.D, name="overhead")
