"""The tuned AprilTag detector on three real photographs, scored against AprilTag 3's own detections.

The photographs (NASA Swarmathon, the AprilTag 3 library's test images) show 47 tag36h11 markers, all id 0,
on cubes: small (10-45 px), blurred, JPEG-compressed, at all angles. A reference tag is matched when one
detection has all four corners within 2 px of it; detections that match none are "extra" (some are tags
AprilTag 3 itself missed, e.g. steep cube sides).
"""

from __future__ import annotations

import sys

import cv2
import numpy as np
import pytest
from helpers import REPO, SHARED

from tracker.photo_detector import detect_markers

if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

from bench.corner_match import load_apriltag_reference, match_corners  # noqa: E402

PHOTOS = SHARED / "data" / "apriltag-swarmathon"

pytestmark = pytest.mark.skipif(not (PHOTOS / "README.md").exists(),
                                reason=f"{PHOTOS} is absent: the AprilTag test photographs are not in this checkout")


def _photos() -> list[tuple[str, np.ndarray, np.ndarray]]:
    out = []
    for image in sorted(PHOTOS.glob("*.jpg")):
        _, corners = load_apriltag_reference(image.with_suffix(".txt"))
        out.append((image.name, cv2.imread(str(image)), corners))
    return out


def test_tuned_detector_finds_at_least_43_of_the_47_reference_tags():
    photos = _photos()
    assert sum(len(ref) for _, _, ref in photos) == 47
    matched = extra = 0
    for name, image, reference in photos:
        corners, ids = detect_markers(image, "DICT_APRILTAG_36h11")
        score = match_corners(corners, reference, tolerance=2.0)
        assert set(ids.tolist()) <= {0}, f"{name}: ids other than 0 are false decodings"
        print(f"{name}: {score.matched}/{score.references} matched within 2 px "
              f"(median corner error {np.median(score.errors_px):.2f} px), {score.extra} extra")
        matched, extra = matched + score.matched, extra + score.extra
    print(f"tuned detector: {matched}/47 reference tags matched within 2 px, {extra} extra detections")
    assert matched >= 43


def test_reference_corners_match_themselves_and_nothing_else():
    _, _, reference = _photos()[0]
    shuffled = reference[::-1, ::-1]  # other corner order and direction: still the same tags
    assert match_corners(shuffled, reference).matched == len(reference)
    assert match_corners(reference + 2.5, reference).matched == 0
