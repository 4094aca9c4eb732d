"""A laser scan turned into the policy's 24 ranges: the one definition shared by training, the live agent
and the evaluation service.

Semantics follow REP 117 and the TurtleBot3's LDS-01 driver: a reading that is ``<= 0`` (the LDS-01 driver
publishes 0.0 for a beam with no return: nothing within 3.5 m, closer than its 0.12 m minimum, or a dark or
glancing surface), below ``range_min``, above ``range_max``, inf or NaN is *no return*, not an obstacle. The
policy reads no return as :data:`OBS_RANGE_MAX`, the longest range it was trained on.

Beams are chosen by angle, so any resolution works (360 or 720 beams), with ``angle_min`` 0 or -pi and
either sign of ``angle_increment`` (the driver's ``chronological_order`` option publishes -1 deg steps).
"""

from __future__ import annotations

import math

import numpy as np

OBS_BEAMS = 24  # ranges in the observation
OBS_ANGLES = np.arange(OBS_BEAMS) * (2 * math.pi / OBS_BEAMS)  # rad, counter-clockwise from the heading
OBS_RANGE_MAX = 3.5  # m: the LDS-01's maximum, what the policy reads for "no return"


def valid_returns(ranges: np.ndarray, range_min: float, range_max: float) -> np.ndarray:
    """Mask of readings that are real returns: finite, > 0 and within [range_min, range_max]."""
    ranges = np.asarray(ranges)
    with np.errstate(invalid="ignore"):
        return np.isfinite(ranges) & (ranges > 0) & (ranges >= range_min) & (ranges <= range_max)


def beam_indices(n_beams: int, angle_min: float, angle_increment: float, angles: np.ndarray = OBS_ANGLES) -> np.ndarray:
    """Index of the beam nearest each wanted angle (rad, counter-clockwise from the heading) in a full-turn
    scan of ``n_beams`` beams starting at ``angle_min`` and stepping ``angle_increment`` (either sign)."""
    if n_beams < 1 or not (math.isfinite(angle_increment) and angle_increment != 0):
        raise ValueError(f"cannot index a scan of {n_beams} beams with angle_increment {angle_increment}")
    steps = (np.asarray(angles, dtype=np.float64) - angle_min) / angle_increment
    return np.rint(steps).astype(np.int64) % n_beams


def observation_ranges(ranges: np.ndarray, angle_min: float, angle_increment: float, range_min: float,
                       range_max: float) -> np.ndarray:
    """The policy's 24 ranges (..., 24) float32 from scans (..., n_beams) of any resolution and direction:
    no-return readings become :data:`OBS_RANGE_MAX`, returns are clipped to [0, OBS_RANGE_MAX]."""
    ranges = np.asarray(ranges)
    picked = ranges[..., beam_indices(ranges.shape[-1], angle_min, angle_increment)].astype(np.float32)
    ok = valid_returns(picked, range_min, range_max)
    picked = np.where(ok, picked, np.float32(OBS_RANGE_MAX))
    return np.clip(picked, np.float32(0.0), np.float32(OBS_RANGE_MAX))
