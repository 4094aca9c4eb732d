"""From approximate marker corners in a frame to a measured robot pose on the floor.

Both ways of finding a marker end here: corners decoded by the ArUco detector, or corners predicted from
the robot's filtered pose (tracking mode, which skips the detector and checks the marker's id from its
bits instead). The outer edges are sampled around those corners, mapped onto the plane z = marker height
(the parallax correction) and fitted with a square; when the square's corners moved from the guess, they
seed a second pass, so a prediction a pixel or two off still ends on the edges.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass

import cv2
import numpy as np

from domain.markers import aruco_dictionary
from tracker.config import TrackerConfig
from tracker.detector import marker_cells, sample_edges, to_gray
from tracker.floor import FloorModel
from tracker.marker_fit import MarkerFit, fit_square

_CORNERS = np.array([[-0.5, 0.5], [0.5, 0.5], [0.5, -0.5], [-0.5, -0.5]])  # ArUco order, marker frame
SETTLED_PX = 0.3  # stop refining once no corner moves more than this (px)
MAX_PASSES = 2


@dataclass(frozen=True)
class Measurement:
    x: float  # robot centre, metres
    y: float
    yaw: float
    quality: float  # 0..1 from the edge fit


class MarkerMeasurer:
    """Turns corner guesses into measurements; counts why it rejects one in ``faults``."""

    def __init__(self, config: TrackerConfig, floor: FloorModel, faults: Counter) -> None:
        self.config = config
        self.floor = floor
        self.faults = faults
        self.dictionary = aruco_dictionary(config.dictionary)
        self.cells = marker_cells(self.dictionary)
        # Where to read the marker, in its own frame as fractions of its side (x ahead, y left, centre 0):
        # the code bits' cell centres row by row from corner 0, the black border, the white plate outside it.
        bits, cells = self.dictionary.markerSize, self.cells
        centres = (np.arange(bits) + 1.5) / cells - 0.5
        code = [(u, -v) for v in centres for u in centres]
        ring = (0.5 / cells - 0.5, 0.5 - 0.5 / cells)
        border = [(u, v) for v in ring for u in centres] + [(u, v) for u in ring for v in centres]
        white = [(u, v) for v in (-0.5 - 0.5 / cells, 0.5 + 0.5 / cells) for u in centres]
        self._reads = np.array(code + border + white)
        self._n_code, self._n_black = len(code), len(border)

    # --- geometry -------------------------------------------------------------------------------

    def marker_centre(self, x: float, y: float, yaw: float, sign: float = 1.0) -> tuple[float, float]:
        """Marker centre of a robot at (x, y, yaw); ``sign=-1``: the robot centre of a marker at (x, y, yaw)."""
        ox, oy = self.config.marker_offset
        cos, sin = math.cos(yaw), math.sin(yaw)
        return x + sign * (cos * ox - sin * oy), y + sign * (sin * ox + cos * oy)

    def marker_corners(self, x: float, y: float, yaw: float) -> np.ndarray:
        """Pixels (4, 2) of the marker corners, ArUco order, of a robot at (x, y, yaw)."""
        size = self.config.marker_size
        return self._marker_px(_CORNERS, self.marker_centre(x, y, yaw), yaw, (size, size))

    def _marker_px(self, local: np.ndarray, centre, yaw: float, size: tuple[float, float]) -> np.ndarray:
        """Pixels of points given in the marker's frame as fractions of its side (N, 2)."""
        cos, sin = math.cos(yaw), math.sin(yaw)
        scaled = local * size
        plane = scaled @ np.array([[cos, sin], [-sin, cos]]) + centre
        return self.floor.plane_to_image(plane, self.config.marker_height)

    # --- measuring ------------------------------------------------------------------------------

    def measure(self, frame: np.ndarray, corners: np.ndarray, marker_id: int, verify: bool) -> Measurement | None:
        """Refine ``corners`` (pixels, ArUco order) onto the marker's edges and measure the robot.

        ``verify``: corners that did not come from the detector must show ``marker_id``'s bit pattern.
        """
        crop = self._crop(frame, corners)
        if crop is None:
            return None
        gray, offset = crop
        c = self.config
        fit = None
        for _ in range(MAX_PASSES):
            edges, sides = sample_edges(gray, corners - offset, self.cells)
            fit = fit_square(self.floor.image_to_plane(edges + offset, c.marker_height), sides)
            if fit is None:
                self.faults["edge_fit_failed"] += 1
                return None
            refined = self._marker_px(_CORNERS, (fit.x, fit.y), fit.yaw, (fit.size_x, fit.size_y))
            moved = float(np.abs(refined - corners).max())
            corners = refined
            if moved < SETTLED_PX:
                break
        if max(abs(fit.size_x / c.marker_size - 1), abs(fit.size_y / c.marker_size - 1)) > c.size_tolerance:
            self.faults["size_mismatch"] += 1
            return None
        if verify and not self._shows_id(gray, offset, fit, marker_id):
            self.faults["id_not_verified"] += 1
            return None
        x, y = self.marker_centre(fit.x, fit.y, fit.yaw, sign=-1.0)
        if c.bounds is not None:
            xmin, xmax, ymin, ymax = c.bounds
            m = c.bounds_margin
            if not (xmin - m <= x <= xmax + m and ymin - m <= y <= ymax + m):
                self.faults["out_of_bounds"] += 1
                return None
        return Measurement(x, y, fit.yaw, self._quality(fit))

    def _crop(self, frame: np.ndarray, corners: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        """Grey crop holding the marker and its edge profiles; None if the marker is not wholly in view."""
        height, width = frame.shape[:2]
        side = float(np.linalg.norm(corners[1] - corners[0]))
        reach = max(side / self.cells, 2.0) + 2.0
        lo = np.floor(corners.min(axis=0) - reach).astype(int)
        hi = np.ceil(corners.max(axis=0) + reach).astype(int) + 1
        if not np.all(np.isfinite(corners)) or lo[0] < 0 or lo[1] < 0 or hi[0] > width or hi[1] > height:
            return None
        return to_gray(frame[lo[1]:hi[1], lo[0]:hi[0]]), lo.astype(np.float64)

    def _shows_id(self, gray: np.ndarray, offset: np.ndarray, fit: MarkerFit, marker_id: int) -> bool:
        """Does the fitted marker's bit grid read as ``marker_id`` (within the dictionary's correction bits)?"""
        px = self._marker_px(self._reads, (fit.x, fit.y), fit.yaw, (fit.size_x, fit.size_y)) - offset
        values = cv2.remap(gray, px.astype(np.float32)[None], None, cv2.INTER_LINEAR).ravel().astype(np.float32)
        n_code, n_black = self._n_code, self._n_black
        black, white = values[n_code:n_code + n_black], values[n_code + n_black:]
        low, high = float(black.sum()) / n_black, float(white.sum()) / len(white)
        if high - low < 20:  # no contrast: not a marker (or hidden)
            return False
        threshold = (low + high) / 2
        if np.count_nonzero(black > threshold) > 0.1 * n_black:  # the black border is not black
            return False
        size = self.dictionary.markerSize
        bits = (values[:n_code] > threshold).astype(np.uint8).reshape(size, size)
        return self.dictionary.getDistanceToId(bits, marker_id, False) <= self.dictionary.maxCorrectionBits

    @staticmethod
    def _quality(fit: MarkerFit) -> float:
        """1 for a clean square; lower as edge points scatter (in units of a 1080p pixel, ~4 mm) or drop out."""
        return float(fit.inliers * math.exp(-0.5 * (fit.rms / 0.004) ** 2))
