"""ArUco detection on the full frame or inside regions of interest, and subpixel edge sampling.

OpenCV's detector finds and decodes the markers; its corners are good to about half a pixel, which at
25 px per marker side is ~1.5 deg of yaw. :func:`sample_edges` then locates the marker's four outer edges
to a small fraction of a pixel along one profile per pixel of each side, and :mod:`tracker.measure` fits a
square to them in the floor frame.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import cv2
import numpy as np

from domain.markers import aruco_dictionary

Roi = tuple[int, int, int, int]  # x0, y0, x1, y1 (exclusive), pixels


@dataclass(frozen=True)
class Detection:
    marker_id: int
    corners: np.ndarray  # (4, 2) pixels in the full frame, ArUco order (marker TL, TR, BR, BL)


def to_gray(image: np.ndarray) -> np.ndarray:
    """A grey copy of a BGR or BGRA frame (a grey frame as it is): the tracker's one colour conversion."""
    if image.ndim == 2:
        return image
    if image.ndim == 3 and image.shape[2] in (3, 4):
        return cv2.cvtColor(image, cv2.COLOR_BGR2GRAY if image.shape[2] == 3 else cv2.COLOR_BGRA2GRAY)
    raise ValueError(f"expected a BGR or grey image, got an array of shape {image.shape}")


def marker_cells(dictionary: cv2.aruco.Dictionary, border_bits: int = 1) -> int:
    """Cells across a marker, border included (6 for the 4x4 dictionaries)."""
    return int(dictionary.markerSize) + 2 * border_bits


class MarkerDetector:
    """ArUco detection: one detector tuned for whole frames, one for crops around a predicted marker."""

    def __init__(self, dictionary: str = "DICT_4X4_50", roi_scale: float = 3.0) -> None:
        self.dictionary = aruco_dictionary(dictionary)
        self._full = cv2.aruco.ArucoDetector(self.dictionary, self._params())
        # A crop is roi_scale marker sides across, so the marker's perimeter relative to it is known.
        perimeter = 4.0 / roi_scale
        self._roi = cv2.aruco.ArucoDetector(self.dictionary, self._params(
            minMarkerPerimeterRate=0.4 * perimeter, maxMarkerPerimeterRate=min(4.0, 2.5 * perimeter),
            adaptiveThreshWinSizeMin=5, adaptiveThreshWinSizeMax=15, adaptiveThreshWinSizeStep=10,
            minDistanceToBorder=1))

    @staticmethod
    def _params(**overrides) -> cv2.aruco.DetectorParameters:
        params = cv2.aruco.DetectorParameters()
        params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_NONE  # edges are refined by sample_edges
        for key, value in overrides.items():
            setattr(params, key, value)
        return params

    def detect(self, frame: np.ndarray, roi: Roi | None = None) -> list[Detection]:
        """Markers in the whole frame or in ``roi`` (corners in full-frame pixels). Only the crop is
        converted to grey, so a search around one robot never touches the rest of the frame."""
        x0, y0 = (0, 0) if roi is None else roi[:2]
        crop = frame if roi is None else frame[roi[1]:roi[3], roi[0]:roi[2]]
        corners, ids, _ = (self._full if roi is None else self._roi).detectMarkers(to_gray(crop))
        if ids is None:
            return []
        offset = np.array([x0, y0], dtype=np.float64)
        return [Detection(i, c.reshape(4, 2).astype(np.float64) + offset)
                for i, c in zip(ids.ravel().tolist(), corners)]


@lru_cache(maxsize=64)
def _profile_layout(n: int, half: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Offsets across the edge (0.25 px steps), fractions along it, side labels, offsets between steps."""
    offsets = np.linspace(-half, half, int(round(2 * half / 0.25)) + 1)
    return offsets, np.linspace(0.0, 1.0, n), np.repeat(np.arange(4), n), (offsets[:-1] + offsets[1:]) / 2


def sample_edges(gray: np.ndarray, corners: np.ndarray, cells: int) -> tuple[np.ndarray, np.ndarray]:
    """Subpixel points (N, 2) on the marker's four outer edges and the side (N,) each lies on (side k runs
    from corner k to corner k+1).

    Along each side, a cell away from the corners, one intensity profile per pixel is read across the edge
    (bilinear, 0.25 px steps). The edge is the centroid of the darkening-inwards gradient: the
    opposite-signed edges of the code bits just inside are ignored, and a symmetric blur (defocus, motion)
    leaves it in place. Profiles without a clear edge (weak against their side's strongest) are dropped.
    """
    corners = np.asarray(corners, dtype=np.float64)
    d = corners[[1, 2, 3, 0]] - corners
    lengths = np.hypot(d[:, 0], d[:, 1])
    direction = d / lengths[:, None]
    normal = direction[:, ::-1] * [1.0, -1.0]
    if normal[0] @ (corners[0] + 0.5 * d[0] - corners.mean(axis=0)) < 0:
        normal = -normal  # now every normal points out of the marker
    side = float(lengths.mean())
    cell = side / cells
    n = max(4, int(side * (cells - 2) / cells))
    offsets, t, labels, mid = _profile_layout(n, round(max(0.75 * cell, 1.5), 2))
    along = t * (lengths[:, None] - 2 * cell) + cell  # (4, n) distances from corner k
    base = (corners[:, None, :] + along[..., None] * direction[:, None, :]).reshape(-1, 2)
    normals = np.repeat(normal, n, axis=0)
    grid = (base[:, None, :] - offsets[None, :, None] * normals[:, None, :]).astype(np.float32)  # outside -> in
    profiles = cv2.remap(gray, grid, None, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    darkening = profiles[:, :-1].astype(np.float32) - profiles[:, 1:]  # > 0 where it darkens going inwards
    peak = darkening.max(axis=1)
    darkening -= 0.25 * peak[:, None]
    np.maximum(darkening, 0.0, out=darkening)
    weight = darkening.sum(axis=1)
    side_peak = peak.reshape(4, n).max(axis=1)  # a side blurred along the motion has a flatter edge
    good = (peak > np.repeat(np.maximum(0.3 * side_peak, 0.1 * side_peak.max()), n)) & (weight > 0)
    shift = darkening[good] @ mid / weight[good]
    return base[good] - shift[:, None] * normals[good], labels[good]
