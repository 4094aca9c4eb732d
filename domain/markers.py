"""Fiducial marker models: the predefined ArUco and AprilTag dictionaries of ``cv2.aruco``, by name.

The one place a dictionary name (``"DICT_4X4_50"``, ``"DICT_APRILTAG_36h11"``, ...) becomes a dictionary:
worlds name the floor markers' dictionary, the tracker detects and decodes with it, the simulator draws
marker images from it (``sim.markers``).
"""

from __future__ import annotations

from functools import cache

import cv2

DICTIONARIES = sorted(name for name in dir(cv2.aruco) if name.startswith("DICT_"))


@cache
def aruco_dictionary(name: str) -> cv2.aruco.Dictionary:
    """The predefined dictionary called ``name`` (``"DICT_4X4_50"``, ``"DICT_APRILTAG_36h11"``, ...)."""
    if name not in DICTIONARIES:
        raise ValueError(f"unknown ArUco dictionary {name!r} (known: {', '.join(DICTIONARIES)})")
    return cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, name))


def modules(dictionary: str) -> int:
    """Cells across the black square: the data bits plus the one-module black border on each side."""
    return aruco_dictionary(dictionary).markerSize + 2
