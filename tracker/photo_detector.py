"""The second marker detector: whole-frame, two-pass detection of AprilTag 36h11 in real photographs.

The floor calibration (:mod:`tracker.calibration`) finds the floor markers with it, in a few still frames
where time does not matter; the live tracker uses :class:`tracker.detector.MarkerDetector` (fast, inside
crops around each robot's predicted marker).

OpenCV's default ``DetectorParameters`` are tuned for large, crisp, printed ArUco markers. Real camera
frames of AprilTags differ in three ways, each answered by one group of settings:

* tags 10-20 px across, softened by demosaicing and JPEG: a marker's 8 cells then span 1-2.5 px each, so
  bits are read from the centre third of each cell only (``perspectiveRemoveIgnoredMarginPerCell``) and
  a second pass runs on the frame upscaled 1.5x, where the candidate quad's corners land closer to the
  true ones relative to a cell (the main cause of failed decoding at that size);
* uneven light across a scene: adaptive-threshold windows from 3 to 51 px in steps of 8, so that both a
  small tag's cells and a large tag's border separate from their surround, with a slightly higher
  threshold constant that keeps textured floor (asphalt, carpet) from forming candidate quads;
* corners: contour-based refinement (``CORNER_REFINE_CONTOUR``) fits lines to the whole border, which
  holds up better than the corner-window methods on blurred, small tags.

The first pass runs on an unsharp-masked copy of the frame (undoes part of the lens and JPEG blur). The
figures on the AprilTag 3 test photographs are in BENCHMARKS.md ("photos"), made by ``bench/photos.py``.
"""

from __future__ import annotations

import cv2
import numpy as np

from domain.markers import aruco_dictionary
from tracker.detector import to_gray

UPSCALE = 1.5  # second pass, for markers too small to decode at the native resolution
SHARPEN = 0.8  # unsharp-mask amount of the first pass (sigma 1 px)


def tuned_detector_parameters() -> cv2.aruco.DetectorParameters:
    """Detector parameters for AprilTag 36h11 (and other dictionaries) in real camera frames."""
    p = cv2.aruco.DetectorParameters()
    p.adaptiveThreshWinSizeMin = 3
    p.adaptiveThreshWinSizeMax = 53
    p.adaptiveThreshWinSizeStep = 8
    p.adaptiveThreshConstant = 10
    p.perspectiveRemoveIgnoredMarginPerCell = 0.33
    p.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_CONTOUR
    return p


def _unsharp(gray: np.ndarray, amount: float) -> np.ndarray:
    blurred = cv2.GaussianBlur(gray, (0, 0), 1.0)
    return cv2.addWeighted(gray, 1.0 + amount, blurred, -amount, 0.0)


def detect_markers(image: np.ndarray, dictionary_name: str = "DICT_APRILTAG_36h11",
                   params: cv2.aruco.DetectorParameters | None = None, *, upscale: float | None = UPSCALE,
                   sharpen: float = SHARPEN) -> tuple[np.ndarray, np.ndarray]:
    """Markers in a whole frame: corners (N, 4, 2) float32 in ArUco order (pixel centres at integers) and
    ids (N,) int32.

    ``params`` default to :func:`tuned_detector_parameters`. Pass one runs on the frame unsharp-masked by
    ``sharpen`` (0 turns it off); pass two, unless ``upscale`` is None, on the frame resized by ``upscale``.
    A marker found by both passes is kept from the first (same id, centres less than half a side apart).
    """
    gray = to_gray(image)
    detector = cv2.aruco.ArucoDetector(aruco_dictionary(dictionary_name), params or tuned_detector_parameters())
    passes = [(1.0, _unsharp(gray, sharpen) if sharpen > 0 else gray)]
    if upscale and upscale != 1.0:
        passes.append((upscale, cv2.resize(gray, None, fx=upscale, fy=upscale, interpolation=cv2.INTER_CUBIC)))
    found: list[tuple[int, np.ndarray]] = []
    for scale, img in passes:
        corners, ids, _ = detector.detectMarkers(img)
        if ids is None:
            continue
        for marker_id, c in zip(ids.ravel().tolist(), corners):
            c = ((c.reshape(4, 2) + 0.5) / scale - 0.5).astype(np.float32)  # back to full-frame pixels
            if not any(marker_id == i and _same_place(c, k) for i, k in found):
                found.append((marker_id, c))
    if not found:
        return np.zeros((0, 4, 2), np.float32), np.zeros(0, np.int32)
    return np.stack([c for _, c in found]), np.array([i for i, _ in found], np.int32)


def _same_place(a: np.ndarray, b: np.ndarray) -> bool:
    side = float(np.linalg.norm(b[1] - b[0]))
    return float(np.linalg.norm(a.mean(axis=0) - b.mean(axis=0))) < 0.5 * side
