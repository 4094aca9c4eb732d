"""Driving back to the start after a trial, as the evaluation service asks (``{"command": "return"}`` on
``arena/NS/agent/control``), so an operator need not carry the robot back.

The request names the start pose, the route to it (waypoints the service planned around the world's
obstacles, :func:`domain.route.plan_route`; the last one is the start point), the tolerances the service
will check the arrival against, and the controller:

* ``path``: :class:`GoToPose`, a plain go-to-pose controller along the waypoints: turn on the spot towards
  the next waypoint, drive to it steering proportionally (slowing down near the last one), then turn on the
  spot to the start heading. It aims well inside the service's tolerances (30 % of the distance, half the
  heading), so tracker noise at the edge of them cannot make the arrival flicker.
* ``policy``: the trained policy drives to the start point as to a goal (it avoids what its laser sees, but
  stops within its goal radius, 0.25 m), then :class:`GoToPose` does the last straight approach and the turn.

It drives only on fresh input: the agent holds as in a trial when the pose is stale or the tracker lost
the robot. A stop command, a new goal (the next trial) or another return request ends it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from domain.world import Bounds

MAX_WAYPOINTS = 200
LINEAR = 0.15  # m/s cruise: the policy's own speed, well under the Burger's 0.22
ANGULAR = 1.0  # rad/s at most while turning
MIN_ANGULAR = 0.2  # rad/s: slower turns stall on a real Burger's motors
TURN_FIRST = 0.25  # rad: a bearing error beyond this turns on the spot before driving (straight legs)
WAYPOINT_REACHED = 0.10  # m: an intermediate waypoint counts as passed this close
AIM = (0.3, 0.5)  # of the service's (position, heading) tolerances: where the controller aims


def wrap(angle: float) -> float:
    return math.remainder(angle, math.tau)


@dataclass(frozen=True)
class ReturnRequest:
    pose: tuple[float, float, float]  # the start: x, y, yaw
    path: tuple[tuple[float, float], ...]  # waypoints, the last one the start point
    tolerance: tuple[float, float]  # m, rad: what the service accepts as "at the start"
    controller: str = "path"  # path | policy


def parse_request(command: dict, bounds: Bounds) -> ReturnRequest:
    """The request in ``command``; ValueError says what is wrong with it (then it is refused)."""
    try:
        pose = tuple(float(v) for v in command["pose"])
        path = tuple((float(p[0]), float(p[1])) for p in command.get("path") or [pose[:2]])
        tolerance = tuple(float(v) for v in command["tolerance"])
        controller = command.get("controller", "path")
    except (KeyError, TypeError, ValueError, IndexError):
        raise ValueError("a return needs pose [x, y, yaw], tolerance [m, rad] and optionally path [[x, y], ...]") from None
    if len(pose) != 3 or len(tolerance) != 2 or not all(math.isfinite(v) for v in (*pose, *tolerance)):
        raise ValueError("return pose needs 3 and tolerance 2 finite numbers")
    if not (0 < tolerance[0] <= 1.0 and 0 < tolerance[1] <= math.pi):
        raise ValueError(f"return tolerance {tolerance} outside (0, 1] m, (0, pi] rad")
    if not 1 <= len(path) <= MAX_WAYPOINTS:
        raise ValueError(f"a return path has 1 to {MAX_WAYPOINTS} waypoints, not {len(path)}")
    for x, y in (*path, pose[:2]):
        if not (math.isfinite(x) and math.isfinite(y) and bounds.contains(x, y)):
            raise ValueError(f"return waypoint ({x}, {y}) outside the bounds")
    if math.hypot(path[-1][0] - pose[0], path[-1][1] - pose[1]) > 1e-6:
        path = (*path, pose[:2])
    if controller not in ("path", "policy"):
        raise ValueError(f"return controller must be 'path' or 'policy', not {controller!r}")
    return ReturnRequest(pose, path, tolerance, controller)


class GoToPose:
    """Waypoints, then the heading: (v, w) from the latest pose. ``phase``: turning | driving | aligning | done."""

    def __init__(self, path: tuple[tuple[float, float], ...], yaw: float, tolerance: tuple[float, float]) -> None:
        self.path, self.yaw = path, yaw
        self.position_aim, self.heading_aim = AIM[0] * tolerance[0], AIM[1] * tolerance[1]
        self.tolerance = tolerance
        self.next = 0  # index of the waypoint driven to
        self.phase = "turning"

    def command(self, x: float, y: float, yaw: float) -> tuple[float, float]:
        last = len(self.path) - 1
        while self.next < last and math.hypot(self.path[self.next][0] - x,
                                              self.path[self.next][1] - y) < WAYPOINT_REACHED:
            self.next += 1
        tx, ty = self.path[self.next]
        distance = math.hypot(tx - x, ty - y)
        at_point = self.next == last and distance < (self.tolerance[0] if self.phase in ("aligning", "done")
                                                     else self.position_aim)
        if at_point:  # (once there, only leaving the service's tolerance makes it drive again)
            error = wrap(self.yaw - yaw)
            if abs(error) < (self.tolerance[1] if self.phase == "done" else self.heading_aim):
                self.phase = "done"
                return 0.0, 0.0
            self.phase = "aligning"
            return 0.0, _turn(error)
        bearing = wrap(math.atan2(ty - y, tx - x) - yaw)
        if abs(bearing) > (TURN_FIRST if self.phase != "driving" else 2 * TURN_FIRST):
            self.phase = "turning"
            return 0.0, _turn(bearing)
        self.phase = "driving"
        slow = distance if self.next == last else math.inf
        v = min(LINEAR, 0.6 * slow + 0.02) * max(0.0, math.cos(bearing))
        return v, max(-ANGULAR, min(ANGULAR, 2.0 * bearing))


def _turn(error: float) -> float:
    w = max(-ANGULAR, min(ANGULAR, 1.5 * error))
    return math.copysign(max(MIN_ANGULAR, abs(w)), error)
