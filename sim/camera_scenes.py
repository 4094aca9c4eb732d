"""Rendered overhead-camera scenes with exact ground truth, for the tracker's tests and benchmarks.

The reference set-up is the one the accuracy targets are stated for: the stage3 world (4 x 4 m) seen by
the default wide-angle camera (k1 = -0.2) 2.8 m above its centre, a 0.12 m DICT_4X4_50 marker 0.20 m above
the floor, sensor noise sigma 3, and TurtleBot3 Burger motion (up to 0.22 m/s and 2.84 rad/s, the turn
command switching every 0.2 s as the DQN agent does).

The floor homography here is fitted to the *true* corners of the world's floor markers, i.e. what a
perfect arena calibration measures, so scores are the tracker's own. :func:`tracker_fields` hands a scene's
camera, floor and marker set-up over as the keyword arguments of ``tracker.config.TrackerConfig`` (plain
values: the simulator does not import the tracker).
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass
from functools import lru_cache

import cv2
import numpy as np

from domain.camera import CameraPose, default_camera, undistort_pixels
from domain.geometry import wrap_angle
from domain.world import load_world
from sim.render import OverheadRenderer, RenderOptions, RobotView

BURGER_V, BURGER_W = 0.22, 2.84  # TurtleBot3 Burger limits
EXPOSURE = 0.083  # s: motion blur of 5 px at full speed on a 1920 x 1080 frame (3.3 px at 1280 x 720)


@lru_cache(maxsize=4)
def renderer(width: int = 1920, height: int = 1080, world: str = "stage3", noise_sigma: float = 3.0,
             blur: bool = True, marker_offset: tuple[float, float] = (0.0, 0.0), seed: int = 0) -> OverheadRenderer:
    """A (cached) renderer of the reference set-up; ``blur`` turns on motion blur (``EXPOSURE``)."""
    w = load_world(world)
    mount = CameraPose.from_world(w)
    cam = default_camera(w, width, height, mount=mount)
    options = RenderOptions(noise_sigma=noise_sigma, exposure=EXPOSURE if blur else 0.0, marker_offset=marker_offset)
    return OverheadRenderer(w, cam, mount, options, seed=seed)


def floor_homography(r: OverheadRenderer) -> np.ndarray:
    """Normalised image -> floor homography from the floor markers' true image corners."""
    ms = r.world.markers
    image = np.concatenate([undistort_pixels(f.corners_px, r.camera) for f in r.render()[1].floor_markers])
    floor = np.concatenate([m.corners(ms.size) for m in ms.items])
    H, _ = cv2.findHomography(image, floor, 0)
    return H / H[2, 2]


def tracker_fields(r: OverheadRenderer, whitelist: dict[int, str] | None = None, **overrides) -> dict:
    """The tracker configuration matching the renderer, as ``TrackerConfig(**tracker_fields(r))`` takes it
    (``overrides``: any other TrackerConfig field)."""
    b, o = r.world.bounds, r.options
    fields = dict(K=r.camera.K, D=r.camera.D, floor_homography=floor_homography(r), whitelist=whitelist or {0: "tb3_1"},
                  dictionary=o.marker_dictionary, marker_size=o.marker_size, marker_height=o.marker_height,
                  marker_offset=o.marker_offset, bounds=(b.xmin, b.xmax, b.ymin, b.ymax))
    return {**fields, **overrides}


@dataclass(frozen=True)
class Trajectory:
    """Poses (N, 3) x, y, yaw and body velocities (N, 2) v, w at times t (N,)."""

    t: np.ndarray
    poses: np.ndarray
    velocity: np.ndarray


def burger_trajectory(n: int, dt: float, start: tuple[float, float, float], seed: int = 0,
                      bounds=(0.25, 3.75, -3.75, -0.25), lag: float = 0.08) -> Trajectory:
    """A TurtleBot3 Burger at full speed picking a turn rate from {-1, -0.5, 0, 0.5, 1} x 2.84 rad/s every
    0.2 s (first-order motor lag ``lag`` s), turning hard away from the arena's edge when it nears it."""
    rng = np.random.default_rng(seed)
    x, y, yaw = start
    w = 0.0
    command = 0.0
    poses, vel = [], []
    every = max(1, round(0.2 / dt))
    for i in range(n):
        if i % every == 0:
            command = BURGER_W * rng.choice([-1.0, -0.5, 0.0, 0.5, 1.0])
        ahead = (x + 0.4 * math.cos(yaw), y + 0.4 * math.sin(yaw))
        if not (bounds[0] < ahead[0] < bounds[1] and bounds[2] < ahead[1] < bounds[3]):
            command = BURGER_W  # keep turning until heading back inside
        w += (command - w) * min(1.0, dt / lag)
        poses.append((x, y, yaw))
        vel.append((BURGER_V, w))
        if abs(w) < 1e-9:
            x, y = x + BURGER_V * dt * math.cos(yaw), y + BURGER_V * dt * math.sin(yaw)
        else:
            x += BURGER_V / w * (math.sin(yaw + w * dt) - math.sin(yaw))
            y -= BURGER_V / w * (math.cos(yaw + w * dt) - math.cos(yaw))
        yaw = float(wrap_angle(yaw + w * dt))
    return Trajectory(np.arange(n) * dt, np.array(poses), np.array(vel))


def gain(i: int) -> float:
    """Exposure/gain drifting between 0.65 and 1.35 over a few seconds, as auto-exposure does."""
    return 1.0 + 0.35 * math.sin(i / 23.0)


@dataclass(frozen=True, eq=False)
class RenderedFrame:
    image: np.ndarray
    t: float
    index: int
    truth: list[tuple[int, float, float, float, bool]]  # marker id, x, y, yaw, marker fully visible


def render_frames(r: OverheadRenderer, robots: dict[int, Trajectory], occlusions=None,
                  vary_gain: bool = True) -> Iterator[RenderedFrame]:
    """Frames of every robot (marker id -> trajectory) moving together. ``occlusions`` maps a frame index to
    {marker id: (u0, v0, u1, v1)} (see ``sim.render.RobotView``); a marker counts as visible when it is
    wholly in view and not occluded. The sequence starts the renderer's frame noise afresh
    (:meth:`OverheadRenderer.restart`): the same arguments give the same frames, whatever was rendered before."""
    occlusions = occlusions or {}
    r.restart()
    n = len(next(iter(robots.values())).t)
    for i in range(n):
        views, hidden = [], occlusions.get(i, {})
        for marker_id, traj in robots.items():
            views.append(RobotView(tuple(traj.poses[i]), marker_id, tuple(traj.velocity[i]), hidden.get(marker_id)))
        t = float(next(iter(robots.values())).t[i])
        image, truth = r.render(views, t)
        if vary_gain:
            image = cv2.convertScaleAbs(image, alpha=gain(i))
        rows = [(v.marker_id, *v.pose, bool(rt.in_view and v.occlusion is None)) for v, rt in zip(views, truth.robots)]
        yield RenderedFrame(image, t, i, rows)
