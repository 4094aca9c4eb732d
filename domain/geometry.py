"""Exact 2D geometry against a world's obstacles: signed clearance and ray casting, batched in numpy.

Boxes arrive as their four counter-clockwise edges (``World.segments``), cylinders as (cx, cy, r). Every
query is vectorised over many points; arrays are laid out obstacle-major with the points innermost, so
numpy's inner loops run over the long, contiguous axis. Clearance is float64; the per-beam arithmetic is
float32 (ranges within 1e-4 m even for grazing beams, far below the lidar's 0.01 m noise).

Skipping work exactly: from a point outside a convex box, the first hit of any ray and the nearest
boundary point both lie on an edge facing the point. An edge whose outward side misses the world's region
(the arena interior) therefore never matters for points inside that region; those edges (the back and
ends of the outer walls) are dropped once, and points outside the region fall back to every edge.
An origin inside an obstacle sees range 0 on every beam: its beams are blocked at the emitter.

:func:`wrap_angle` is the one angle convention of poses and headings: radians in [-pi, pi).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from domain.world import World

_F32 = np.float32


class _Edges:
    """Box edges grouped by box (consecutive, counter-clockwise), as flat arrays."""

    def __init__(self, start: np.ndarray, edge: np.ndarray, box: np.ndarray):
        self.start, self.edge = start, edge  # (S, 2) each
        self.len2 = np.maximum((edge**2).sum(axis=1), np.finfo(float).tiny)[:, None]
        self.group_starts = np.flatnonzero(np.r_[True, box[1:] != box[:-1]]) if len(box) else box

    def __len__(self) -> int:
        return len(self.start)

    def subset(self, rows: np.ndarray, box: np.ndarray) -> _Edges:
        return _Edges(self.start[rows], self.edge[rows], box[rows])


class Obstacles:
    """A world's boxes and cylinders as arrays ready for batched queries; ``region`` (xmin, xmax, ymin,
    ymax) is where query points usually lie (the arena interior), used only to skip irrelevant edges."""

    def __init__(self, segments: np.ndarray, circles: np.ndarray, region: tuple | None = None):
        segments = np.asarray(segments, dtype=np.float64).reshape(-1, 4)
        self.circles = np.asarray(circles, dtype=np.float64).reshape(-1, 3).copy()  # (C, 3)
        if len(segments) % 4:
            raise ValueError(f"segments come four per box (counter-clockwise edges), got {len(segments)}")
        if np.any(self.circles[:, 2] <= 0):
            raise ValueError("circle radii must be positive")
        box = np.arange(len(segments)) // 4
        self._all = _Edges(segments[:, :2].copy(), segments[:, 2:] - segments[:, :2], box)
        self.region = None if region is None else tuple(float(v) for v in region)
        self._inner = self._all if region is None else self._all.subset(self._facing_region(box), box)

    @classmethod
    def of(cls, world: World) -> Obstacles:
        b = world.bounds
        return cls(world.segments, world.circles, region=(b.xmin, b.xmax, b.ymin, b.ymax))

    def _facing_region(self, box: np.ndarray) -> np.ndarray:
        """Rows of the edges whose outward side reaches into the region (all four edges of a box that
        would otherwise keep none, so every box stays represented)."""
        xmin, xmax, ymin, ymax = self.region
        corners = np.array([[xmin, ymin], [xmax, ymin], [xmax, ymax], [xmin, ymax]])
        w = self._all.start[:, None, :] - corners  # (S, 4 corners, 2)
        side = w[..., 0] * self._all.edge[:, None, 1] - w[..., 1] * self._all.edge[:, None, 0]
        faces = (side < 0).any(axis=1)
        faces |= ~np.bincount(box, weights=faces, minlength=box.max(initial=-1) + 1).astype(bool)[box]
        return np.flatnonzero(faces)

    def edge_arrays(self, inner: bool = False):
        """``(start (S, 2), edge (S, 2), squared length (S, 1), first row of each box)`` of the region's edges
        (``inner``) or of every edge: what a compiled mirror of these queries needs (``sim.step_kernel``)."""
        edges = self._inner if inner else self._all
        return edges.start, edges.edge, edges.len2, edges.group_starts

    def clearance(self, points: np.ndarray) -> np.ndarray:
        """Signed distance (N,) from each point to the nearest obstacle surface, negative inside one."""
        points = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        out = np.empty(len(points))
        for edges, rows in self._edge_sets(points):
            out[rows] = self._clearance(_EdgeTerms(edges, points[rows]), points[rows])
        return out

    def cast(self, origins: np.ndarray, yaws: np.ndarray, offsets: np.ndarray) -> np.ndarray:
        """Distance (N, K) float32 from ``origins[n]`` along the beam at angle ``yaws[n] + offsets[k]`` to
        the first obstacle surface; ``inf`` where the beam hits nothing, 0 from inside an obstacle."""
        return self.sense(origins, yaws, offsets)[1]

    def sense(self, origins: np.ndarray, yaws: np.ndarray, offsets: np.ndarray):
        """``(clearance(origins), cast(origins, yaws, offsets))``, sharing their common work."""
        origins = np.asarray(origins, dtype=np.float64).reshape(-1, 2)
        yaws = np.asarray(yaws, dtype=np.float64).reshape(-1)
        offsets = np.asarray(offsets, dtype=np.float64).reshape(-1)
        if len(yaws) != len(origins):
            raise ValueError(f"expected one yaw per origin, got {len(yaws)} yaws for {len(origins)} origins")
        clear = np.empty(len(origins))
        ranges = np.empty((len(origins), len(offsets)), dtype=_F32)
        for edges, rows in self._edge_sets(origins):
            terms = _EdgeTerms(edges, origins[rows])
            clear[rows] = self._clearance(terms, origins[rows])
            ranges[rows] = self._cast(terms, origins[rows], yaws[rows], offsets, clear[rows] < 0)
        return clear, ranges

    def _edge_sets(self, points: np.ndarray) -> list:
        """``(edges, rows)`` covering all points: the region's edges for the points inside it, every edge
        for the others."""
        if self.region is None:
            return [(self._all, slice(None))]
        xmin, xmax, ymin, ymax = self.region
        inside = (points >= (xmin, ymin)) & (points <= (xmax, ymax))
        inside = inside[:, 0] & inside[:, 1]
        if inside.all():
            return [(self._inner, slice(None))]
        return [(edges, rows) for edges, rows in ((self._inner, inside), (self._all, ~inside)) if rows.any()]

    def _clearance(self, terms: _EdgeTerms, points: np.ndarray) -> np.ndarray:
        best = np.full(len(points), np.inf)
        if terms.dist is not None:
            dist = np.minimum.reduceat(terms.dist, terms.edges.group_starts, axis=0)  # (B, N)
            inside = np.logical_and.reduceat(terms.side > 0, terms.edges.group_starts, axis=0)
            best = np.where(inside, -dist, dist).min(axis=0)
        if len(self.circles):
            to_centre = np.hypot(self.circles[:, 0, None] - points[:, 0], self.circles[:, 1, None] - points[:, 1])
            best = np.minimum(best, (to_centre - self.circles[:, 2, None]).min(axis=0))
        return best

    def _cast(self, terms: _EdgeTerms, origins, yaws, offsets, blocked) -> np.ndarray:
        n = len(origins)
        cos_yaw, sin_yaw = np.cos(yaws), np.sin(yaws)
        beam_cos = np.cos(offsets).astype(_F32)[:, None]  # (K, 1): beam directions in the robot frame
        beam_sin = np.sin(offsets).astype(_F32)[:, None]
        best = np.full((len(offsets), n), np.inf, dtype=_F32)  # (K, N)
        with np.errstate(divide="ignore", invalid="ignore"):  # misses are NaN or inf by design
            if terms.dist is not None:
                _nearest_edge_hits(terms, cos_yaw, sin_yaw, beam_cos, beam_sin, best)
            if len(self.circles):
                _nearest_circle_hits(self.circles, origins, cos_yaw, sin_yaw, beam_cos, beam_sin, best)
        if blocked.any():
            best[:, blocked] = 0.0
        return best.T


class _EdgeTerms:
    """Per (edge, point) quantities shared by clearance and ray casting, laid out (S, N)."""

    def __init__(self, edges: _Edges, points: np.ndarray):
        self.edges = edges
        self.dist = None
        if not len(edges) or not len(points):
            return
        ex, ey = edges.edge[:, 0, None], edges.edge[:, 1, None]
        self.wx = edges.start[:, 0, None] - points[:, 0]  # w = edge start - point
        self.wy = edges.start[:, 1, None] - points[:, 1]
        self.side = self.wx * ey - self.wy * ex  # w x e: > 0 when the point is on the box's inner side
        along = np.minimum(np.maximum(-(self.wx * ex + self.wy * ey) / edges.len2, 0.0), 1.0)
        self.dist = np.hypot(self.wx + along * ex, self.wy + along * ey)


def _nearest_edge_hits(terms: _EdgeTerms, cos_yaw, sin_yaw, beam_cos, beam_sin, best) -> None:
    """Fold into ``best`` (K, N) the nearest hit of every beam on the edges facing its origin."""
    ex, ey = terms.edges.edge[:, 0, None], terms.edges.edge[:, 1, None]
    # Into each robot's frame, where beam k points along d = (beam_cos[k], beam_sin[k]); arrays (M, 1, N).
    wx, wy = _rotated(terms.wx, terms.wy, cos_yaw, sin_yaw)
    ex, ey = _rotated(ex, ey, cos_yaw, sin_yaw)
    # origin + t d = start + u e with w = start - origin: t = (w x e) / (d x e), u = (w x d) / (d x e).
    # For an edge facing the origin (w x e < 0) a hit needs d x e < 0 and 0 <= u <= 1. With
    # D = -(d x e) and A = -(w x d) that is: A >= 0 and D - A >= 0, then t = -(w x e) / D.
    # Selects on irregular masks are slow in numpy, so misses become NaN (sqrt of a negative), which the
    # NaN-ignoring fmin drops; edges facing away get an infinite numerator.
    reach = np.where(terms.side < 0, -terms.side, np.inf).astype(_F32)[:, None, :]
    denom = np.multiply(beam_sin, ex)
    denom -= beam_cos * ey  # D, (M, K, N)
    numer = np.multiply(beam_cos, wy)
    numer -= beam_sin * wx  # A
    slack = np.subtract(denom, numer)
    np.minimum(slack, numer, out=slack)  # >= 0 exactly on a hit
    np.sqrt(slack, out=slack)
    slack *= 0  # 0 on a hit, NaN on a miss
    np.divide(reach, denom, out=denom)  # t
    np.maximum(denom, slack, out=denom)
    np.fmin(best, np.fmin.reduce(denom, axis=0), out=best)


def _nearest_circle_hits(circles, origins, cos_yaw, sin_yaw, beam_cos, beam_sin, best) -> None:
    """Fold into ``best`` (K, N) the nearest hit of every beam on the circles (origins outside them)."""
    wx = circles[:, 0, None] - origins[:, 0]  # (C, N) origin -> centre
    wy = circles[:, 1, None] - origins[:, 1]
    excess = (wx * wx + wy * wy - circles[:, 2, None] ** 2).astype(_F32)[:, None, :]  # > 0 outside
    wx, wy = _rotated(wx, wy, cos_yaw, sin_yaw)
    # |t d - w| = r  ->  t = b - sqrt(b^2 - excess) with b = d . w. Using b * |b| folds "circle behind the
    # origin" (b < 0) into a negative discriminant, since excess > 0; misses give NaN, dropped by fmin.
    along = np.multiply(beam_cos, wx)
    along += beam_sin * wy  # b, (C, K, N)
    disc = np.abs(along)
    disc *= along
    disc -= excess
    np.sqrt(disc, out=disc)
    along -= disc
    np.fmin(best, np.fmin.reduce(along, axis=0), out=best)


def _rotated(x: np.ndarray, y: np.ndarray, cos_yaw: np.ndarray, sin_yaw: np.ndarray):
    """World-frame vectors (rows, N) into the frame of robot n (yaw n), as float32 (rows, 1, N)."""
    return (
        (cos_yaw * x + sin_yaw * y).astype(_F32)[:, None, :],
        (cos_yaw * y - sin_yaw * x).astype(_F32)[:, None, :],
    )


def clearance(world: World, points: np.ndarray) -> np.ndarray:
    """Signed distance (N,) from points (N, 2) to the world's nearest obstacle, negative inside one."""
    return world.obstacles.clearance(points)


def wrap_angle(angle: np.ndarray) -> np.ndarray:
    """Angles wrapped to [-pi, pi)."""
    return (np.asarray(angle) + np.pi) % (2 * np.pi) - np.pi
