"""Frames of the overhead camera with robots in the arena, and their exact ground truth.

``OverheadRenderer`` draws the static scene once (see :mod:`sim.scene`); each frame then only copies it,
composites every robot (body, marker plate) into a small region of interest, blurs that region along the
robot's motion, and applies gain and sensor noise to the whole frame in one pass. The robot marker is
pasted by a homography onto the ``cv2.projectPoints`` projection of its 3D corners, so the corners in the
frame are exactly the ground truth returned with it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Annotated

import cv2
import numpy as np
from pydantic import AfterValidator, Field, model_validator

from domain.camera import CameraInfo, CameraPose, default_camera, project
from domain.config import FrozenConfig
from domain.markers import aruco_dictionary, modules
from domain.world import World, load_world
from sim.markers import marker_texture, paste_texture
from sim.scene import ShadowBand, fill_polygon, render_static

__all__ = ["FloorMarkerTruth", "FrameTruth", "OverheadRenderer", "RenderOptions", "RobotTruth", "RobotView",
           "ShadowBand"]

ROBOT_SIDE, ROBOT_TOP = (36, 36, 40), (56, 56, 60)  # BGR, TurtleBot3's dark plates
PLATE_WHITE, INK_BLACK = 235, 25
OCCLUDER = (80, 100, 120)
NOISE_PAD = 64  # the noise bank is this much larger than a frame; each frame reads it at a random offset
Positive = Annotated[float, Field(gt=0)]


def _known_dictionary(name: str) -> str:
    aruco_dictionary(name)  # fails early on an unknown name
    return name


class RenderOptions(FrozenConfig):
    """What the camera sees and how badly. Lengths in metres; the defaults are a TurtleBot3 Burger with a
    DICT_4X4_50 marker (12 cm black square) on a 16 cm white plate 20 cm above the floor.

    ``exposure`` (s) > 0 turns on motion blur along each robot's motion during the exposure;
    ``noise_sigma`` is Gaussian sensor noise in grey levels; ``gain`` scales every pixel."""

    marker_dictionary: Annotated[str, AfterValidator(_known_dictionary)] = "DICT_4X4_50"
    marker_size: Positive = 0.12
    plate_size: float = 0.16
    marker_height: Positive = 0.20
    marker_offset: tuple[float, float] = (0.0, 0.0)  # marker centre in the robot frame (x forward, y left)
    body_size: tuple[Positive, Positive] = (0.14, 0.18)  # length along the heading, width
    body_height: Positive = 0.19
    wall_height: Positive = 0.25
    cylinder_height: Positive = 0.25
    exposure: float = Field(0.0, ge=0)
    noise_sigma: float = Field(0.0, ge=0)
    gain: Positive = 1.0
    shadow: ShadowBand | None = None

    @model_validator(mode="after")
    def _plate_holds_the_marker(self) -> RenderOptions:
        if self.plate_size < self.marker_size:
            raise ValueError(f"plate_size ({self.plate_size}) must be at least marker_size ({self.marker_size})")
        return self


@dataclass(frozen=True)
class RobotView:
    """One robot in a frame. ``velocity`` = (v m/s, w rad/s) in the body frame drives motion blur.
    ``occlusion`` = (u0, v0, u1, v1) hides a rectangle of the marker: fractions of its black square, u along
    the marker's x axis (the heading), v along its image rows (from the robot's left side to its right);
    values outside [0, 1] reach onto the plate."""

    pose: tuple[float, float, float]
    marker_id: int = 0
    velocity: tuple[float, float] = (0.0, 0.0)
    occlusion: tuple[float, float, float, float] | None = None

    def __post_init__(self) -> None:
        box = self.occlusion
        if box is not None and not (box[0] < box[2] and box[1] < box[3]):
            raise ValueError(f"occlusion must be (u0, v0, u1, v1) with u0 < u1 and v0 < v1, got {self.occlusion}")


@dataclass(frozen=True, eq=False)
class RobotTruth:
    pose: tuple[float, float, float]
    marker_id: int
    marker_corners_px: np.ndarray  # (4, 2) ArUco order, distorted pixels
    marker_center_px: np.ndarray  # (2,) the projected 3D marker centre
    in_view: bool  # all four corners inside the image
    blur_px: float  # motion-blur length in pixels; 0 when under 1 px (then nothing is blurred)


@dataclass(frozen=True, eq=False)
class FloorMarkerTruth:
    id: int
    corners_px: np.ndarray  # (4, 2) ArUco order
    in_view: bool


@dataclass(frozen=True, eq=False)
class FrameTruth:
    t: float
    robots: list[RobotTruth]
    floor_markers: list[FloorMarkerTruth] = field(default_factory=list)


def _square(side: float, z: float, center=(0.0, 0.0)) -> np.ndarray:
    """A horizontal square's corners (4, 3) in ArUco order seen from above (x right, y up)."""
    h = side / 2
    return np.array([[-h, h, z], [h, h, z], [h, -h, z], [-h, -h, z]]) + [center[0], center[1], 0.0]


def _advance(pose, velocity, dt: float) -> tuple[float, float, float]:
    """Unicycle motion for ``dt`` seconds (exact arcs)."""
    x, y, yaw = pose
    v, w = velocity
    if abs(w) < 1e-9:
        return x + v * dt * math.cos(yaw), y + v * dt * math.sin(yaw), yaw
    return (x + v / w * (math.sin(yaw + w * dt) - math.sin(yaw)),
            y - v / w * (math.cos(yaw + w * dt) - math.cos(yaw)), yaw + w * dt)


def _place(local: np.ndarray, pose) -> np.ndarray:
    c, s = math.cos(pose[2]), math.sin(pose[2])
    return local @ np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]]) + [pose[0], pose[1], 0.0]


def _motion_kernel(shift: np.ndarray) -> np.ndarray:
    """A normalized line kernel as long as ``shift`` (pixels) and along it, centred."""
    length = float(np.hypot(*shift))
    k = 2 * math.ceil(length / 2) + 1
    kernel = np.zeros((k, k), np.float32)
    kernel[k // 2] = np.clip(length / 2 + 0.5 - np.abs(np.arange(k) - k // 2), 0.0, 1.0)
    turn = cv2.getRotationMatrix2D((k // 2, k // 2), -math.degrees(math.atan2(shift[1], shift[0])), 1.0)
    kernel = cv2.warpAffine(kernel, turn, (k, k), flags=cv2.INTER_LINEAR)
    return kernel / kernel.sum()


class OverheadRenderer:
    """Renders frames of ``world`` as seen by ``cam`` at ``mount`` (defaults: the world's own camera mount
    and :func:`domain.camera.default_camera` at 1280 x 720). Deterministic for a ``seed``."""

    def __init__(self, world: World | str, cam: CameraInfo | None = None, mount: CameraPose | None = None,
                 options: RenderOptions | None = None, seed: int = 0):
        self.world = load_world(world)
        self.mount = mount or CameraPose.from_world(self.world)
        self.camera = cam or default_camera(self.world, mount=self.mount)
        self.options = options or RenderOptions()
        self._rng = np.random.default_rng(seed)
        o = self.options
        self._static, self._light = render_static(self.world, self.camera, self.mount, o.wall_height,
                                                  o.cylinder_height, o.shadow, self._rng)
        self._static.setflags(write=False)
        self._floor_truth = self._floor_markers()
        self._noise = None
        if o.noise_sigma > 0:
            shape = (self.camera.height + NOISE_PAD, self.camera.width + NOISE_PAD, 3)
            self._noise = np.round(self._rng.normal(0.0, o.noise_sigma, shape)).astype(np.int16)
        self._first_frame_state = self._rng.bit_generator.state  # where restart() puts the per-frame stream
        lx, ly = o.body_size
        body = np.array([[lx / 2, ly / 2], [-lx / 2, ly / 2], [-lx / 2, -ly / 2], [lx / 2, -ly / 2]])
        self._local = np.concatenate([
            np.column_stack([body, np.zeros(4)]), np.column_stack([body, np.full(4, o.body_height)]),
            _square(o.plate_size, o.marker_height, o.marker_offset),
            _square(o.marker_size, o.marker_height, o.marker_offset),
            [[o.marker_offset[0], o.marker_offset[1], o.marker_height]],
        ])  # rows: body bottom 0-3, body top 4-7, plate 8-11, marker corners 12-15, marker centre 16
        self._textures: dict[int, tuple[np.ndarray, np.ndarray]] = {}

    @property
    def background(self) -> np.ndarray:
        """The static scene without robots or per-frame effects (read-only)."""
        return self._static

    def _floor_markers(self) -> list[FloorMarkerTruth]:
        ms = self.world.markers
        out = []
        for m in ms.items:
            px = project(np.column_stack([m.corners(ms.size), np.zeros(4)]), self.camera, self.mount)
            out.append(FloorMarkerTruth(m.id, px, self._inside(px)))
        return out

    def _inside(self, px: np.ndarray) -> bool:
        w, h = self.camera.width, self.camera.height
        return bool(np.all(np.isfinite(px)) and np.all((px >= 0) & (px <= [w - 1, h - 1])))

    def _texture(self, marker_id: int) -> tuple[np.ndarray, np.ndarray]:
        """The marker-on-plate texture for an id, at about the frame's own scale."""
        if marker_id not in self._textures:
            o = self.options
            depth = self.mount.position[2] - o.marker_height
            module_px = max(1, math.ceil(self.camera.K[0, 0] * o.marker_size / depth / modules(o.marker_dictionary)))
            side_px = modules(o.marker_dictionary) * module_px
            margin_px = round((o.plate_size - o.marker_size) / 2 / o.marker_size * side_px)
            self._textures[marker_id] = marker_texture(o.marker_dictionary, marker_id, module_px, margin_px,
                                                       INK_BLACK, PLATE_WHITE)
        return self._textures[marker_id]

    def restart(self) -> None:
        """Put the per-frame random stream (the noise offsets) back to where the constructor left it, so a
        sequence rendered next is the same whatever this renderer drew before (a shared, cached renderer)."""
        self._rng.bit_generator.state = self._first_frame_state

    def render(self, robots=(), t: float = 0.0) -> tuple[np.ndarray, FrameTruth]:
        """One BGR uint8 frame with ``robots`` (RobotView) in it, and the frame's ground truth."""
        frame = self._static.copy()
        truths = [self._draw_robot(frame, view) for view in robots]
        o = self.options
        if self._noise is not None:
            dy, dx = self._rng.integers(0, NOISE_PAD + 1, size=2)
            noise = self._noise[dy:dy + frame.shape[0], dx:dx + frame.shape[1]]
            frame = cv2.addWeighted(frame, o.gain, noise, 1.0, 0.0, dtype=cv2.CV_8U)
        elif o.gain != 1.0:
            frame = cv2.convertScaleAbs(frame, alpha=o.gain)
        return frame, FrameTruth(t, truths, self._floor_truth)

    def _draw_robot(self, frame: np.ndarray, view: RobotView) -> RobotTruth:
        o = self.options
        texture, quad = self._texture(view.marker_id)
        points = [_place(self._local, view.pose)]
        if o.exposure > 0:
            ends = [_advance(view.pose, view.velocity, s * o.exposure / 2) for s in (-1, 1)]
            points += [_place(self._local[16:], pose) for pose in ends]
        px = project(np.concatenate(points), self.camera, self.mount)
        shift = px[18] - px[17] if o.exposure > 0 else np.zeros(2)
        blur = float(np.hypot(*shift)) if np.all(np.isfinite(shift)) else 0.0
        truth = RobotTruth(tuple(view.pose), view.marker_id, px[12:16], px[16], self._inside(px[12:16]),
                           blur if blur >= 1.0 else 0.0)
        if not np.all(np.isfinite(px[:17])):
            return truth
        pad = math.ceil(truth.blur_px / 2) + 2
        x0, y0 = np.maximum(np.floor(px[:12].min(axis=0)).astype(int) - pad, 0)
        x1, y1 = np.minimum(np.ceil(px[:12].max(axis=0)).astype(int) + pad + 1, [frame.shape[1], frame.shape[0]])
        if x1 <= x0 or y1 <= y0:
            return truth
        local = px[:16] - [x0, y0]
        layer = np.zeros((y1 - y0, x1 - x0, 3), np.uint8)
        mask = np.zeros(layer.shape[:2], np.uint8)
        hull = cv2.convexHull(np.float32(local[:8]))[:, 0]
        fill_polygon(layer, hull, ROBOT_SIDE)
        fill_polygon(mask, hull, 255)
        fill_polygon(layer, local[4:8], ROBOT_TOP)
        fill_polygon(layer, local[8:12], (PLATE_WHITE,) * 3)
        fill_polygon(mask, local[8:12], 255)
        H = paste_texture(layer, texture, quad, local[12:16])
        if view.occlusion is not None:
            u0, v0, u1, v1 = view.occlusion
            span = quad[2] - quad[0]
            rect = quad[0] + np.array([[u0, v0], [u1, v0], [u1, v1], [u0, v1]]) * span
            hidden = cv2.perspectiveTransform(rect[None], H)[0]
            fill_polygon(layer, hidden, OCCLUDER)
            fill_polygon(mask, hidden, 255)
        if truth.blur_px:
            kernel = _motion_kernel(shift)
            layer = cv2.filter2D(layer, -1, kernel, borderType=cv2.BORDER_CONSTANT)
            mask = cv2.filter2D(mask, -1, kernel, borderType=cv2.BORDER_CONSTANT)
        color = layer.astype(np.float32)
        if self._light is not None:
            color *= self._light[y0:y1, x0:x1, None]
        roi = frame[y0:y1, x0:x1]
        alpha = mask.astype(np.float32)[..., None] / 255.0
        roi[:] = np.clip(roi * (1.0 - alpha) + color + 0.5, 0, 255).astype(np.uint8)
        return truth
