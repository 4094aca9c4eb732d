"""What the tracking pipeline needs to know: camera, floor, markers, robots, search and filter settings."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from pydantic import Field

from domain.config import FrozenConfig
from domain.markers import aruco_dictionary
from tracker.filter import FilterSettings
from wire.keys import check_namespace


class RoiSettings(FrozenConfig):
    """Where to look for markers.

    A tracked robot is first measured at its predicted corners, then searched in a crop ``scale`` marker
    sides wide around its predicted position (wider as the prediction ages). The whole frame is searched for
    robots still missing: on every frame for one missed or lost under ``lost_search_for`` seconds ago
    (re-acquisition at the first frame it is visible again), every ``full_frame_every`` frames for the
    others (robots that appear). ``tracking=False`` searches the whole frame every frame instead (no
    prediction, no crops): slower, for comparison and diagnosis.
    """

    scale: float = Field(3.0, ge=2.0)  # marker sides
    full_frame_every: int = Field(30, ge=1)  # frames
    lost_search_for: float = 10.0
    tracking: bool = True


@dataclass(frozen=True)
class TrackerConfig:
    """Everything the pipeline needs. Lengths in metres, angles in radians.

    ``floor_homography`` maps undistorted normalised image coordinates (``cv2.undistortPoints(px, K, D)``)
    to world floor coordinates on z = 0; :func:`tracker.floor.normalised_from_pixel_homography` converts an
    undistorted-pixel one. ``marker_offset`` is the marker centre in the robot frame (x ahead, y left);
    the marker's x axis points along the robot's heading. ``whitelist`` maps marker ids to robot
    namespaces; any other id never yields a pose. ``bounds`` (xmin, xmax, ymin, ymax), when given, rejects
    detections more than ``bounds_margin`` outside the arena.
    """

    K: np.ndarray
    D: np.ndarray
    floor_homography: np.ndarray
    whitelist: dict[int, str] = field(default_factory=lambda: {0: "tb3_1"})
    dictionary: str = "DICT_4X4_50"
    marker_size: float = 0.12
    marker_height: float = 0.20
    marker_offset: tuple[float, float] = (0.0, 0.0)
    size_tolerance: float = 0.2  # a fitted square this far (relative) from marker_size is not our marker
    bounds: tuple[float, float, float, float] | None = None
    bounds_margin: float = 0.5
    roi: RoiSettings = field(default_factory=RoiSettings)
    filter: FilterSettings = field(default_factory=FilterSettings)

    def __post_init__(self) -> None:
        ids = aruco_dictionary(self.dictionary).bytesList.shape[0]  # raises on an unknown name
        if not self.whitelist:
            raise ValueError("the whitelist is empty: map at least one marker id to a robot namespace")
        names = [check_namespace(ns) for ns in self.whitelist.values()]
        if len(set(names)) != len(names):
            raise ValueError(f"two marker ids map to the same robot: {self.whitelist}")
        if any(not 0 <= int(i) < ids for i in self.whitelist):
            raise ValueError(f"marker ids must be in 0..{ids - 1} for {self.dictionary}: {sorted(self.whitelist)}")
        if not (self.marker_size > 0 and math.isfinite(self.marker_size)):
            raise ValueError(f"marker_size must be positive, got {self.marker_size}")
        if not (0 <= self.marker_height < 2.0):
            raise ValueError(f"marker_height must be in [0, 2) m, got {self.marker_height}")


def parse_whitelist(items: list[str] | None) -> dict[int, str]:
    """CLI ``--robot 0=tb3_1 --robot 1=tb3_2`` -> {0: 'tb3_1', 1: 'tb3_2'} (default {0: 'tb3_1'})."""
    if not items:
        return {0: "tb3_1"}
    out: dict[int, str] = {}
    for item in items:
        marker, sep, ns = item.partition("=")
        if not sep or not marker.strip().isdigit():
            raise ValueError(f"--robot {item!r}: expected MARKER_ID=NAMESPACE, e.g. 0=tb3_1")
        if int(marker) in out:
            raise ValueError(f"--robot {item!r}: marker {int(marker)} is already {out[int(marker)]!r}")
        out[int(marker)] = check_namespace(ns.strip())
    return out
