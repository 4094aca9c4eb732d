"""The static part of the overhead view (floor, walls, cylinders, floor markers), rendered once per camera.

The scene is drawn with straight-edged polygons into an ideal, distortion-free pinhole image (where a
planar marker is exactly a homography of its texture and a prism's silhouette is the convex hull of its
projected corners), then resampled through the lens distortion with ``cv2.remap``. Tall things are drawn
in 3D, sides first and tops last, so they lean away from the image centre as a real wide-angle view shows.
:func:`normalized_map` is that resampling's inverse lens map: the ideal coordinates of every image pixel.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
from pydantic import Field
from scipy.interpolate import RectBivariateSpline

from domain.camera import CameraInfo, CameraPose, undistort_pixels
from domain.config import FrozenConfig
from domain.markers import modules
from domain.world import World
from sim.markers import marker_texture, paste_texture

FLOOR = (112, 124, 134)  # BGR, a grey-beige lab floor
WALL_TOP, WALL_SIDE = (212, 216, 220), (150, 156, 162)
CYLINDER_TOP, CYLINDER_SIDE = (70, 120, 190), (45, 85, 140)
FLOOR_TEXEL = 0.005  # metres per floor-texture pixel
FLOOR_MARGIN = 0.5  # floor texture reaches this far beyond the walls


class ShadowBand(FrozenConfig):
    """A straight shadow across the floor (a beam or a person between the lamp and the arena).

    The band is centred on the line through ``through`` at ``angle_deg`` (world frame), ``width`` metres
    wide, and removes ``darkness`` of the light in its core with a linear ramp ``softness`` metres wide
    at each edge. It is applied in image space to everything seen over that floor."""

    through: tuple[float, float] = (0.0, 0.0)
    angle_deg: float = 30.0
    width: float = Field(0.4, gt=0)
    darkness: float = Field(0.5, ge=0.0, le=1.0)
    softness: float = Field(0.1, ge=0)

    def light(self, floor_xy: np.ndarray) -> np.ndarray:
        """The fraction of light (..., ) reaching each floor point (..., 2)."""
        a = math.radians(self.angle_deg)
        dx, dy = floor_xy[..., 0] - self.through[0], floor_xy[..., 1] - self.through[1]
        d = np.abs(dy * math.cos(a) - dx * math.sin(a))  # distance from the centre line
        core = np.clip((self.width / 2 - d) / max(self.softness, 1e-9) + 0.5, 0.0, 1.0)
        return (1.0 - self.darkness * core).astype(np.float32)


@dataclass(frozen=True)
class _Canvas:
    """The ideal pinhole image: normalized camera coordinates scaled by ``f`` and shifted by ``offset``."""

    f: float
    offset: np.ndarray
    size: tuple[int, int]  # width, height

    def pixels(self, points_world: np.ndarray, mount: CameraPose) -> np.ndarray:
        cam = points_world @ mount.R.T + mount.t
        return cam[:, :2] / cam[:, 2:3] * self.f + self.offset


def _floor_texture(shape: tuple[int, int], rng: np.random.Generator) -> np.ndarray:
    """Large soft blotches plus fine grain, like a worn floor."""
    h, w = shape
    coarse = rng.normal(0.0, 5.0, (max(h // 80, 2), max(w // 80, 2)))
    blotches = cv2.resize(coarse, (w, h), interpolation=cv2.INTER_CUBIC)
    grain = cv2.GaussianBlur(rng.normal(0.0, 4.0, (h, w)), (0, 0), 0.8)
    shade = (blotches + grain)[..., None]
    return np.clip(np.asarray(FLOOR, dtype=np.float64) + shade, 0, 255).astype(np.uint8)


def fill_polygon(img: np.ndarray, pts: np.ndarray, color) -> None:
    """Anti-aliased polygon with sub-pixel vertices (OpenCV pixel-centre convention)."""
    cv2.fillPoly(img, [np.round(pts * 16).astype(np.int32)], color, lineType=cv2.LINE_AA, shift=4)


def _obstacles(world: World, wall_height: float, cylinder_height: float) -> list[tuple]:
    """(footprint (n, 2), height, top colour, side colour) of every wall and cylinder."""
    ring = np.linspace(0, 2 * math.pi, 96, endpoint=False)
    out = [(box.corners(), wall_height, WALL_TOP, WALL_SIDE) for box in world.walls]
    for x, y, r in world.circles:
        outline = np.column_stack([x + r * np.cos(ring), y + r * np.sin(ring)])
        out.append((outline, cylinder_height, CYLINDER_TOP, CYLINDER_SIDE))
    return out


def _fit_canvas(world: World, mount: CameraPose, f: float, normalized: np.ndarray, valid: np.ndarray,
                obstacles: list) -> _Canvas:
    """The ideal image just large enough for what the camera sees of the scene."""
    pts = [np.column_stack([fp, np.full(len(fp), z)]) for fp, h, *_ in obstacles for z in (0.0, h)]
    b = world.bounds
    pts.append(np.array([[b.xmin, b.ymin, 0], [b.xmax, b.ymax, 0], [b.xmin, b.ymax, 0], [b.xmax, b.ymin, 0]]))
    cam = np.concatenate(pts) @ mount.R.T + mount.t
    scene = cam[cam[:, 2] > 0, :2] / cam[cam[:, 2] > 0, 2:3]
    seen = normalized[valid]
    lo = np.maximum(scene.min(axis=0), seen.min(axis=0)) - 4 / f
    hi = np.minimum(scene.max(axis=0), seen.max(axis=0)) + 4 / f
    if np.any(hi <= lo):
        raise ValueError("the camera sees none of the arena; check its mount")
    f = min(f, 6000 / float(np.max(hi - lo)))  # keep a pathological wide view to a sane canvas
    size = np.ceil((hi - lo) * f).astype(int) + 1
    return _Canvas(f, -lo * f, (int(size[0]), int(size[1])))


def _draw_floor(canvas_img: np.ndarray, canvas: _Canvas, world: World, mount: CameraPose, rng) -> None:
    corners = np.concatenate([box.corners() for box in world.walls] or [np.zeros((1, 2))])
    b = world.bounds
    lo = np.minimum(corners.min(axis=0), [b.xmin, b.ymin]) - FLOOR_MARGIN
    hi = np.maximum(corners.max(axis=0), [b.xmax, b.ymax]) + FLOOR_MARGIN
    w, h = np.ceil((hi - lo) / FLOOR_TEXEL).astype(int)
    texture = _floor_texture((h, w), rng)
    texel_quad = np.array([[-0.5, -0.5], [w - 0.5, -0.5], [w - 0.5, h - 0.5], [-0.5, h - 0.5]])
    world_quad = lo + (texel_quad + 0.5) * FLOOR_TEXEL
    paste_texture(canvas_img, texture, texel_quad, canvas.pixels(np.column_stack([world_quad, np.zeros(4)]), mount))


def _draw_floor_markers(canvas_img: np.ndarray, canvas: _Canvas, world: World, mount: CameraPose) -> None:
    ms = world.markers
    for m in ms.items:
        corners = np.column_stack([m.corners(ms.size), np.zeros(4)])
        depth = float((corners @ mount.R.T + mount.t)[:, 2].mean())
        module_px = max(1, math.ceil(canvas.f * ms.size / depth / modules(ms.dictionary)))
        texture, quad = marker_texture(ms.dictionary, m.id, module_px, margin_px=module_px)
        paste_texture(canvas_img, texture, quad, canvas.pixels(corners, mount))


def _draw_obstacles(canvas_img: np.ndarray, canvas: _Canvas, obstacles: list, mount: CameraPose) -> None:
    nadir = mount.position[:2]
    def distance(o) -> float:  # from the point below the camera to the footprint's outline
        return abs(cv2.pointPolygonTest(np.float32(o[0]), (float(nadir[0]), float(nadir[1])), True))

    far_first = sorted(obstacles, key=distance, reverse=True)
    tops = []
    for footprint, height, top, side in far_first:
        bottom = canvas.pixels(np.column_stack([footprint, np.zeros(len(footprint))]), mount)
        lid = canvas.pixels(np.column_stack([footprint, np.full(len(footprint), height)]), mount)
        fill_polygon(canvas_img, cv2.convexHull(np.float32(np.concatenate([bottom, lid])))[:, 0], side)
        tops.append((height, lid, top))
    for _, lid, top in sorted(tops, key=lambda t: t[0]):  # the highest surface is seen last
        fill_polygon(canvas_img, lid, top)


def normalized_map(cam: CameraInfo, step: int = 4) -> tuple[np.ndarray, np.ndarray]:
    """Ideal normalized coordinates of every pixel (H, W, 2) float32 and a validity mask (H, W) bool.

    Solved exactly on a grid every ``step`` pixels and interpolated with a cubic spline (error well below
    0.01 px), which is about 16 times faster than solving every pixel."""
    us = np.r_[np.arange(0, cam.width - 1, step), cam.width - 1].astype(np.float64)
    vs = np.r_[np.arange(0, cam.height - 1, step), cam.height - 1].astype(np.float64)
    grid = np.stack(np.meshgrid(us, vs), axis=-1).reshape(-1, 2)
    nodes = undistort_pixels(grid, cam).reshape(len(vs), len(us), 2)
    valid = np.isfinite(nodes[..., 0])
    if not valid.any():
        raise ValueError("the camera's distortion model cannot be inverted anywhere in the image")
    if not valid.all():  # fill the folded region with its nearest valid values so the spline stays tame
        from scipy.ndimage import distance_transform_edt

        nearest = distance_transform_edt(~valid, return_distances=False, return_indices=True)
        nodes = nodes[nearest[0], nearest[1]]
    u_out, v_out = np.arange(cam.width), np.arange(cam.height)
    channels = [RectBivariateSpline(vs, us, nodes[..., i])(v_out, u_out) for i in range(2)]
    mask = RectBivariateSpline(vs, us, valid.astype(np.float64), kx=1, ky=1)(v_out, u_out) > 1 - 1e-9
    return np.stack(channels, axis=-1).astype(np.float32), mask


def floor_points(normalized: np.ndarray, mount: CameraPose) -> np.ndarray:
    """Where each pixel's ray meets the floor (..., 2); NaN for rays that never reach it."""
    ones = np.ones(normalized.shape[:-1] + (1,), np.float32)
    rays = np.concatenate([normalized, ones], axis=-1) @ mount.R.astype(np.float32)  # world directions
    origin = mount.position
    with np.errstate(divide="ignore", invalid="ignore"):
        reach = np.where(rays[..., 2] < 0, -origin[2] / rays[..., 2], np.nan)
    return origin[:2] + rays[..., :2] * reach[..., None]


def render_static(world: World, cam: CameraInfo, mount: CameraPose, wall_height: float, cylinder_height: float,
                  shadow: ShadowBand | None, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray | None]:
    """The distorted BGR image of the static scene and, with a shadow, the light factor of each pixel."""
    normalized, valid = normalized_map(cam)
    obstacles = _obstacles(world, wall_height, cylinder_height)
    canvas = _fit_canvas(world, mount, float(cam.K[0, 0]), normalized, valid, obstacles)
    canvas_img = np.empty((canvas.size[1], canvas.size[0], 3), np.uint8)
    canvas_img[:] = FLOOR
    _draw_floor(canvas_img, canvas, world, mount, rng)
    _draw_floor_markers(canvas_img, canvas, world, mount)
    _draw_obstacles(canvas_img, canvas, obstacles, mount)
    maps = normalized * np.float32(canvas.f) + canvas.offset.astype(np.float32)
    image = cv2.remap(canvas_img, maps[..., 0], maps[..., 1], cv2.INTER_LINEAR,
                      borderMode=cv2.BORDER_CONSTANT, borderValue=FLOOR)
    image[~valid] = 0
    if shadow is None:
        return image, None
    light = shadow.light(floor_points(normalized, mount))
    light[~np.isfinite(light)] = 1.0
    image = np.clip(image * light[..., None] + 0.5, 0, 255).astype(np.uint8)
    return image, light
