"""Marker corners to a small fraction of a pixel, from straight lines fitted to the four outer edges.

ArUco's corners follow the dark region's pixel outline, about half a pixel inside the true edge: on a
floor marker 20 px across that shrinks the marker by 5 % and shows up as millimetres of residual in the
floor calibration. Here each outer edge is located along many short profiles across it (centroid of the
darkening-inwards gradient, unbiased under symmetric blur), the points are undistorted with the camera
model, where the edges are exactly straight, and adjacent edge lines are intersected.
"""

from __future__ import annotations

import cv2
import numpy as np

from domain.camera import CameraInfo, undistort_pixels


def edge_points(gray: np.ndarray, quad: np.ndarray, cells: int) -> list[np.ndarray]:
    """Subpixel points (n, 2) on each outer edge of a detected marker quad (side k: corner k -> k + 1)."""
    quad = np.asarray(quad, dtype=np.float64).reshape(4, 2)
    ends = np.roll(quad, -1, axis=0)
    length = np.linalg.norm(ends - quad, axis=1)
    cell = float(length.mean()) / cells
    reach = max(0.75 * cell, 1.5)  # across the edge: into the one-cell black border, out into the margin
    steps = np.arange(-reach, reach + 1e-9, 0.25)  # positive = inwards
    centre = quad.mean(axis=0)
    out = []
    for k in range(4):
        a, b = quad[k], ends[k]
        along = (b - a) / length[k]
        inward = np.array([-along[1], along[0]])
        if inward @ (centre - (a + b) / 2) < 0:
            inward = -inward
        n = max(4, int(length[k]))
        base = a + np.linspace(cell, length[k] - cell, n)[:, None] * along
        grid = (base[:, None, :] + steps[None, :, None] * inward).astype(np.float32)
        profile = cv2.remap(gray, grid[..., 0], grid[..., 1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        darkening = -np.diff(profile.astype(np.float32), axis=1)
        darkening -= 0.25 * darkening.max(axis=1, keepdims=True)
        np.clip(darkening, 0.0, None, out=darkening)
        weight = darkening.sum(axis=1)
        good = weight > 0
        mid = (steps[:-1] + steps[1:]) / 2
        shift = darkening[good] @ mid / weight[good]
        out.append(base[good] + shift[:, None] * inward)
    return out


def refined_corners(gray: np.ndarray, quad: np.ndarray, cells: int, camera: CameraInfo) -> np.ndarray | None:
    """Corners (4, 2) in undistorted pixels (same camera matrix), same order as ``quad``; None when an edge
    could not be measured."""
    lines = []
    for points in edge_points(gray, quad, cells):
        if len(points) < 3:
            return None
        und = undistort_pixels(points, camera) @ camera.K[:2, :2].T + camera.K[:2, 2]
        if not np.all(np.isfinite(und)):
            return None
        vx, vy, x0, y0 = cv2.fitLine(und.astype(np.float32), cv2.DIST_HUBER, 0, 0.01, 0.01).ravel()
        lines.append((np.array([x0, y0], np.float64), np.array([vx, vy], np.float64)))
    corners = []
    for k in range(4):  # corner k is where side k - 1 ends and side k starts
        (p, u), (q, v) = lines[k - 1], lines[k]
        A = np.column_stack([u, -v])
        if abs(np.linalg.det(A)) < 1e-6:
            return None
        s = np.linalg.solve(A, q - p)
        corners.append(p + s[0] * u)
    return np.array(corners)
