"""A laser scan turned into the policy's 24 ranges: the one definition shared by training, the live agent
and the evaluation service.

Semantics follow REP 117 and the TurtleBot3's LDS-01 driver: a reading that is ``<= 0`` (the LDS-01 driver
publishes 0.0 for a beam with no return: nothing within 3.5 m, closer than its 0.12 m minimum, or a dark or
glancing surface), below ``range_min``, above ``range_max``, inf or NaN is *no return*, not an obstacle. The
policy reads no return as :data:`OBS_RANGE_MAX`, the longest range it was trained on.

Two reductions of a scan to 24 ranges, recorded in each model file (``observation.reduction``):

* ``beam`` (the paper's, the stage models'): the beam nearest each of 0, 15, ..., 345 deg.
* ``sector_min`` (the general models'): the nearest real return within +-7.5 deg of each of those angles.
  A thin wall end or a 0.08 m cylinder between two sampled beams is invisible to ``beam``; a sector
  minimum sees it, and a beam that dropped out costs nothing while its neighbours return.

Beams are chosen by angle, so any resolution works (360 or 720 beams), with ``angle_min`` 0 or -pi and
either sign of ``angle_increment`` (the driver's ``chronological_order`` option publishes -1 deg steps).
The policies are trained on the LDS-01's scan, :data:`SCAN_BEAMS` beams from ``angle_min`` 0, whose
:data:`OBSERVED_BEAMS` are the observation's (what a model file records as its observation).
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

OBS_BEAMS = 24  # ranges in the observation
OBS_ANGLES = np.arange(OBS_BEAMS) * (2 * math.pi / OBS_BEAMS)  # rad, counter-clockwise from the heading
OBS_RANGE_MAX = 3.5  # m: the LDS-01's maximum, what the policy reads for "no return"
SECTOR = 2 * math.pi / OBS_BEAMS  # rad, the width of one sector (15 deg)
REDUCTIONS = ("beam", "sector_min")
SCAN_BEAMS = 360  # beams per turn of the LDS-01 (1 deg apart, counter-clockwise from the heading)
OBSERVED_BEAMS = np.arange(0, SCAN_BEAMS, SCAN_BEAMS // OBS_BEAMS)  # the observation's beams (OBS_ANGLES) in it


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
                       range_max: float, reduction: str = "beam") -> np.ndarray:
    """The policy's 24 ranges (..., 24) float32 from scans (..., n_beams) of any resolution and direction:
    no-return readings become :data:`OBS_RANGE_MAX`, returns are clipped to [0, OBS_RANGE_MAX]; ``reduction``
    is ``beam`` (the beam nearest each angle) or ``sector_min`` (the nearest return in each 15 deg sector)."""
    ranges = np.asarray(ranges)
    if reduction == "beam":
        picked = ranges[..., beam_indices(ranges.shape[-1], angle_min, angle_increment)].astype(np.float32)
        ok = valid_returns(picked, range_min, range_max)
        picked = np.where(ok, picked, np.float32(OBS_RANGE_MAX))
    elif reduction == "sector_min":
        members = _sector_members(ranges.shape[-1], float(angle_min), float(angle_increment))
        returns = np.where(valid_returns(ranges, range_min, range_max), ranges, np.inf).astype(np.float32)
        padded = np.concatenate([returns, np.full(returns.shape[:-1] + (1,), np.inf, np.float32)], axis=-1)
        picked = padded[..., members].min(axis=-1)  # (..., 24)
        picked[np.isinf(picked)] = OBS_RANGE_MAX
    else:
        raise ValueError(f"unknown scan reduction {reduction!r}: expected one of {', '.join(REDUCTIONS)}")
    return np.clip(picked, np.float32(0.0), np.float32(OBS_RANGE_MAX))


@lru_cache(maxsize=64)
def _sector_members(n_beams: int, angle_min: float, angle_increment: float) -> np.ndarray:
    """(24, m) beam indices of each sector, padded with ``n_beams`` (the index of an extra "no return")."""
    if n_beams < 1 or not (math.isfinite(angle_increment) and angle_increment != 0):
        raise ValueError(f"cannot index a scan of {n_beams} beams with angle_increment {angle_increment}")
    angles = angle_min + np.arange(n_beams) * angle_increment
    sector = np.rint(angles / SECTOR).astype(np.int64) % OBS_BEAMS
    groups = [np.flatnonzero(sector == k) for k in range(OBS_BEAMS)]
    width = max(1, max(len(g) for g in groups))
    out = np.full((OBS_BEAMS, width), n_beams, dtype=np.int64)
    for k, g in enumerate(groups):
        out[k, : len(g)] = g
    out.setflags(write=False)
    return out
