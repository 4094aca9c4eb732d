"""A square fitted to a marker's four edges in the floor frame: centre, yaw and side lengths.

The edge points of all four sides are fitted together by one least-squares direction: opposite sides
share it, adjacent sides are perpendicular to it, so every one of the ~100 points constrains the yaw (four
corners alone would use four). With points as complex numbers about their side's mean, squaring doubles
their angle, which maps the perpendicular sides onto the parallel ones once negated; the angle of the sum
is twice the best direction (the closed form of the 2 x 2 principal axis). Each side's offset along its
normal then gives the centre. One round of outlier rejection drops profiles spoiled by something lying
across the edge.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class MarkerFit:
    x: float  # marker centre, metres
    y: float
    yaw: float  # direction of the marker's x axis (side 0: corner 0 -> corner 1), radians
    size_x: float  # side lengths along / across the x axis, metres
    size_y: float
    rms: float  # residual of the edge points about the fitted square, metres
    inliers: float  # fraction of edge points kept


def _side_means(z: np.ndarray, sides: np.ndarray) -> np.ndarray:
    counts = np.bincount(sides, minlength=4)
    return (np.bincount(sides, z.real, 4) + 1j * np.bincount(sides, z.imag, 4)) / counts


def _direction(z: np.ndarray, sides: np.ndarray, hint: complex) -> tuple[complex, np.ndarray, np.ndarray]:
    """Unit x axis (complex) minimising every point's squared distance to its side's line; the side means
    and the points' residuals (distance across their own side)."""
    means = _side_means(z, sides)
    q = z - means[sides]
    sign = 1 - 2 * (sides & 1)  # sides 1 and 3 run along y
    doubled = np.sum(sign * q * q)
    e = np.exp(0.5j * np.angle(doubled))
    if (e * np.conj(hint)).real < 0:
        e = -e
    local = q * np.conj(e)  # points in the marker's frame: real along x, imaginary along y
    residuals = np.where(sign > 0, local.imag, local.real)
    return e, means, residuals


def fit_square(points: np.ndarray, sides: np.ndarray, min_points: int = 3) -> MarkerFit | None:
    """Fit the marker square to edge points (N, 2) (plane metres) on sides (N,) 0..3.

    Returns None when a side has too few points to fit (an edge hidden or cut by the image border).
    """
    points = np.asarray(points, dtype=np.float64)
    sides = np.asarray(sides, dtype=np.intp)
    if len(points) != len(sides) or np.bincount(sides, minlength=4).min() < min_points:
        return None
    z = points[:, 0] + 1j * points[:, 1]
    means = _side_means(z, sides)
    hint = (means[0] - means[2]) * -1j  # side 0 (top) lies along +y of side 2 (bottom): x is that turned clockwise
    e, means, res = _direction(z, sides, hint)
    keep = np.abs(res) <= max(3.0 * 1.4826 * float(np.median(np.abs(res))), 1e-4)
    if not keep.all() and np.bincount(sides[keep], minlength=4).min() >= min_points:
        e, means, res = _direction(z[keep], sides[keep], e)
    else:
        keep = np.ones(len(z), dtype=bool)
    local = means * np.conj(e)
    # Sides 0 and 2 sit at +-size_y/2 across the x axis, sides 1 and 3 at +-size_x/2 along it.
    centre = complex((local[1].real + local[3].real) / 2, (local[0].imag + local[2].imag) / 2) * e
    size_x, size_y = abs(local[1].real - local[3].real), abs(local[0].imag - local[2].imag)
    return MarkerFit(float(centre.real), float(centre.imag), float(np.angle(e)), float(size_x), float(size_y),
                     float(np.sqrt(np.mean(res**2))), float(keep.mean()))
