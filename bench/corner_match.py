"""Scoring detected marker corners against reference corners (another detector's output, or ground truth).

A reference marker counts as matched when some detection's four corners all lie within ``tolerance`` px of
its corners, compared as an unordered cycle (any rotation, either direction), so detectors with different
corner orders compare fairly. Each detection matches at most one reference.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

# AprilTag 3 fits its quads with pixel centres at half-integers (it adds 0.5 "for pixel center bias" in
# apriltag_quad_thresh.c); OpenCV puts them at integers. Detections here are in OpenCV's convention.
APRILTAG_PIXEL_OFFSET = 0.5

_NUMBER = re.compile(r"-?\d+(?:\.\d*)?(?:[eE][-+]?\d+)?")


@dataclass(frozen=True)
class MatchScore:
    references: int
    matched: int
    extra: int  # detections that matched no reference
    errors_px: np.ndarray  # worst-corner error of each matched reference

    @property
    def recall(self) -> float:
        return self.matched / self.references if self.references else 0.0


def load_apriltag_reference(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """Reference file lines ``ID, (x0 y0), (x1 y1), (x2 y2), (x3 y3)`` -> ids (N,), corners (N, 4, 2) in
    OpenCV's pixel convention."""
    ids, corners = [], []
    for number, line in enumerate(Path(path).read_text().splitlines(), start=1):
        if not line.strip():
            continue
        values = [float(v) for v in _NUMBER.findall(line)]
        if len(values) != 9:
            raise ValueError(f"{path}:{number}: expected an id and four (x y) corners, got {line!r}")
        ids.append(int(values[0]))
        corners.append(np.reshape(values[1:], (4, 2)) - APRILTAG_PIXEL_OFFSET)
    return np.array(ids, dtype=np.int64), np.array(corners, dtype=np.float64).reshape(-1, 4, 2)


def cycle_error(a: np.ndarray, b: np.ndarray) -> float:
    """The largest corner distance between quads ``a`` and ``b`` (4, 2) at their best cyclic alignment."""
    candidates = [np.roll(order, k, axis=0) for order in (b, b[::-1]) for k in range(4)]
    return min(float(np.max(np.linalg.norm(a - c, axis=1))) for c in candidates)


def match_corners(detected: np.ndarray, reference: np.ndarray, tolerance: float = 2.0) -> MatchScore:
    """Greedy one-to-one matching, closest pairs first, of detected (M, 4, 2) to reference (N, 4, 2)."""
    detected = np.asarray(detected, dtype=np.float64).reshape(-1, 4, 2)
    reference = np.asarray(reference, dtype=np.float64).reshape(-1, 4, 2)
    pairs = sorted((cycle_error(d, r), i, j) for i, d in enumerate(detected) for j, r in enumerate(reference))
    used_det, used_ref, errors = set(), set(), []
    for err, i, j in pairs:
        if err > tolerance:
            break
        if i in used_det or j in used_ref:
            continue
        used_det.add(i)
        used_ref.add(j)
        errors.append(err)
    return MatchScore(len(reference), len(used_ref), len(detected) - len(used_det), np.array(errors))
