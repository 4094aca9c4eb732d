"""Default vs tuned ArUco detection of AprilTag 36h11 on the AprilTag 3 test photographs.

Run: ``.venv/bin/python -m bench.photos [--repeats 5]``. Prints the figures and rewrites the "photos"
section of BENCHMARKS.md: reference tags matched within 2 px (of 47), extra detections, and the median
time per photograph over the repeats, measured in the same run for both detectors.
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import cv2
import numpy as np

from bench.corner_match import APRILTAG_PIXEL_OFFSET, load_apriltag_reference, match_corners
from bench.report import table, write_section
from tracker.photo_detector import detect_markers

PHOTOS = Path(__file__).resolve().parents[2] / "shared" / "data" / "apriltag-swarmathon"
DICTIONARY = "DICT_APRILTAG_36h11"


def default_detector(image: np.ndarray) -> np.ndarray:
    detector = cv2.aruco.ArucoDetector(cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_APRILTAG_36h11))
    corners, _, _ = detector.detectMarkers(cv2.cvtColor(image, cv2.COLOR_BGR2GRAY))
    return np.array(corners, np.float32).reshape(-1, 4, 2)


def tuned_detector(image: np.ndarray) -> np.ndarray:
    return detect_markers(image, DICTIONARY)[0]


def accuracy(detect, photos) -> dict:
    matched = matched_raw = extra = 0
    for image, reference in photos:
        corners = detect(image)
        s = match_corners(corners, reference)
        matched, extra = matched + s.matched, extra + s.extra
        matched_raw += match_corners(corners, reference + APRILTAG_PIXEL_OFFSET).matched
    return {"matched": matched, "matched_raw": matched_raw, "extra": extra}


def timings_ms(detectors: dict, photos, repeats: int) -> dict[str, float]:
    """Mean over photos of the median time; the detectors alternate on each photo, so load drifts on this
    shared machine hit both alike."""
    runs: dict[str, list[list[float]]] = {name: [[] for _ in photos] for name in detectors}
    for _ in range(repeats):
        for k, (image, _) in enumerate(photos):
            for name, detect in detectors.items():
                start = time.perf_counter()
                detect(image)
                runs[name][k].append(time.perf_counter() - start)
    return {name: 1000 * statistics.mean(statistics.median(r) for r in per_photo) for name, per_photo in runs.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    if not PHOTOS.is_dir():
        raise SystemExit(f"{PHOTOS} is absent: nothing to measure")
    photos = [(cv2.imread(str(p)), load_apriltag_reference(p.with_suffix(".txt"))[1]) for p in sorted(PHOTOS.glob("*.jpg"))]
    total = sum(len(ref) for _, ref in photos)
    detectors = {"OpenCV default ArucoDetector": default_detector,
                 "tuned (tracker.photo_detector.detect_markers)": tuned_detector}
    results = {name: accuracy(detect, photos) for name, detect in detectors.items()}
    for name, ms in timings_ms(detectors, photos, args.repeats).items():
        results[name]["ms"] = ms
    base_ms = results["OpenCV default ArucoDetector"]["ms"]
    rows = [[name, f"{r['matched']}/{total}", f"{r['matched_raw']}/{total}", r["extra"], f"{r['ms']:.0f}",
             f"{r['ms'] / base_ms:.1f}x"] for name, r in results.items()]
    body = "\n".join([
        f"## AprilTag 36h11 on real photographs (`python -m bench.photos --repeats {args.repeats}`)", "",
        f"{len(photos)} photographs (799 x 533) of the AprilTag 3 test set, {total} reference tags from AprilTag 3's "
        "own detector. Matched: all four corners within 2 px, the reference shifted by -0.5 px to OpenCV's pixel "
        "convention (\"raw\": unshifted). Extra: detections matching no reference tag within 2 px (corners "
        "further off, or tags the reference itself missed). Time: mean over photographs of the median of "
        f"{args.repeats} runs (the detectors alternating), OpenCV {cv2.__version__}, {cv2.getNumThreads()} threads.", "",
        table(["detector", "matched", "matched (raw)", "extra", "ms / photo", "time vs default"], rows),
    ])
    print(body)
    write_section("photos", body)


if __name__ == "__main__":
    main()
