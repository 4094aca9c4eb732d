"""Which poses a trial may believe: any process on the mesh can publish a robot's ``tracked_pose`` or
``odom``, so one forged message must not decide an outcome.

* :class:`PoseGate` (per source, per trial) refuses a pose no Burger could reach from the last accepted one:
  farther than ``max_speed`` (the firmware clamp, 0.22 m/s) times the stamp time between them plus
  ``jump_margin`` (the tracker's noise and latency jitter). Stamps are forgeable too, so a pose whose stamp
  runs ahead of the wall clock since the trial began by more than ``max_clock_rate`` (the simulator's
  ``--speed`` runs its clock faster) plus ``clock_slack`` is refused as well: a forged stamp can neither buy a
  long jump nor time a trial out. Each source's clock is measured from its own first pose (a real robot's
  clock and the camera host's need not agree). Refused poses are left out of the trial and listed in its event log.
* :func:`disagreement` compares the two sources before a success is decided, where the robot has both.
  Their frames need not agree (a real robot's odometry starts wherever it was switched on; the simulator's
  starts at the world pose), so the other source's displacement since the trial began is carried into the
  decisive frame by the rigid transform between the two start poses, and compared with the decisive pose.
  Odometry drifts with distance (wheel scale error, slip) and the start headings carry the tracker's yaw
  noise, so the tolerance is ``agree_tolerance`` plus ``agree_drift`` times the other source's path length.
"""

from __future__ import annotations

import math
from typing import Annotated, NamedTuple

from pydantic import Field

from domain.config import FrozenConfig
from domain.robot import MAX_LINEAR

Positive = Annotated[float, Field(gt=0)]


class TrustRules(FrozenConfig):
    max_speed: Positive = MAX_LINEAR  # m/s: the Burger's firmware limit
    jump_margin: Positive = 0.05  # m: tracker noise and latency on top of max_speed x stamp time
    max_clock_rate: Positive = 20.0  # stamp seconds per wall-clock second at most (simulation --speed)
    clock_slack: Positive = 1.0  # s of stamp time a pose may run ahead of that
    agree_tolerance: Positive = 0.15  # m: tracker vs odometry at the goal, before drift
    agree_drift: Positive = 0.1  # m of odometry drift per metre driven
    agree_age: Positive = 0.5  # s (wall clock): the other source's pose must be this recent to vouch


class Accepted(NamedTuple):
    x: float
    y: float
    yaw: float
    t: float
    received: float  # time.monotonic()


class PoseGate:
    """One source's poses within a trial: the first (or the ``reference`` from before it) is believed, each
    next one only if a Burger could have made the move."""

    def __init__(self, rules: TrustRules, reference: Accepted | None = None) -> None:
        self.rules = rules
        self.start = self.last = reference
        self.path_length = 0.0

    def refuse(self, x: float, y: float, t: float, received: float) -> str | None:
        """Why this pose is not believed (None: it is)."""
        if self.last is None:
            return None
        r, start = self.rules, self.start
        ahead = (t - start.t) - r.max_clock_rate * (received - start.received)
        if ahead > r.clock_slack:
            return f"stamp {ahead:.1f} s ahead of the wall clock"
        reach = r.max_speed * max(0.0, t - self.last.t) + r.jump_margin
        jump = math.hypot(x - self.last.x, y - self.last.y)
        return f"jump of {jump:.2f} m in {t - self.last.t:.3f} s (at most {reach:.2f} m)" if jump > reach else None

    def accept(self, x: float, y: float, yaw: float, t: float, received: float) -> None:
        if self.last is not None:
            self.path_length += math.hypot(x - self.last.x, y - self.last.y)
        self.last = Accepted(x, y, yaw, t, received)
        if self.start is None:
            self.start = self.last


def disagreement(rules: TrustRules, decisive: PoseGate, other: PoseGate, now: float) -> str | None:
    """Why the other source does not vouch for the decisive one's latest pose (None: it does, or it has not
    been seen in this trial, so there is nothing to compare)."""
    if other.last is None:
        return None
    if now - other.last.received > rules.agree_age:
        return f"no recent pose of the other source ({now - other.last.received:.2f} s old)"
    d0, o0, o, d = decisive.start, other.start, other.last, decisive.last
    turn = d0.yaw - o0.yaw
    dx, dy = o.x - o0.x, o.y - o0.y
    x = d0.x + dx * math.cos(turn) - dy * math.sin(turn)
    y = d0.y + dx * math.sin(turn) + dy * math.cos(turn)
    off = math.hypot(x - d.x, y - d.y)
    allowed = rules.agree_tolerance + rules.agree_drift * other.path_length
    return f"the other source puts the robot {off:.2f} m away (at most {allowed:.2f} m)" if off > allowed else None
