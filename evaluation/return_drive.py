"""Driving the robot back to the session's start between trials, watched from the decisive pose.

Without a teleport (a real robot, or ``arena serve --sim --no-teleport``) the runner asks the robot's agent
to drive back (``{"command": "return", ...}`` on ``arena/NS/agent/control``; the agent owns ``cmd_vel``,
:mod:`agent.return_drive` drives) along a route planned around the world's obstacles
(:func:`domain.route.plan_route`), and follows the drive here on the decisive pose:

* arrived: the robot stands (moving under ``STILL`` m and ``STILL_YAW``) within ``start_position_tolerance``
  and ``start_heading_tolerance`` of the world's spawn for ``SETTLE`` seconds of robot time, so a robot still
  turning or rolling through the tolerance does not count; the next trial then starts (it checks the pose
  again);
* stopped, and the operator asked (event ``return_stopped``, the live ``return`` channel): the robot left
  the arena's bounds shrunk by ``return_margin`` (farther than where it began, which a trial may have ended
  near the edge), came closer to an obstacle than the footprint rule allows (or than it began), the drive
  took longer than ``return_timeout`` of robot time, or the robot was unseen (no decisive pose, or the tracker
  lost it) for ``pause_limit``: a shorter hiccup only makes the agent hold, as in a trial.

:class:`ReturnTrip` is one drive and its guards, read and written under the runner's lock.
"""

from __future__ import annotations

import math
import time
from typing import Any

from domain.route import NoRoute, plan_route
from domain.world import World
from evaluation.runner_config import RunnerConfig

SETTLE = 0.5  # s of robot time standing within the tolerances before the robot counts as back
STILL, STILL_YAW = 0.01, math.radians(2)  # m, rad: moving less than this from where the settling began is standing
EDGE_SLACK = 0.02  # m the robot may get farther outside the margin than it began before the drive stops
CLOSER_SLACK = 0.01  # m closer to an obstacle than it began (when it began inside the footprint margin)


def start_offset(x: float, y: float, yaw: float, world: World) -> tuple[float, float]:
    """Distance (m) and absolute heading error (rad) from the world's spawn."""
    s = world.spawn
    return math.hypot(x - s.x, y - s.y), abs(math.remainder(yaw - s.yaw, math.tau))


def not_at_start(x: float, y: float, yaw: float, world: World, config: RunnerConfig, who: str) -> str | None:
    """Why the pose is not at the start within the tolerances (None: it is)."""
    off, turn = start_offset(x, y, yaw, world)
    if off <= config.start_position_tolerance and turn <= config.start_heading_tolerance:
        return None
    s = world.spawn
    return (f"{who} is at ({x:.3f}, {y:.3f}, {math.degrees(yaw):.0f} deg), {off:.3f} m and {math.degrees(turn):.0f} "
            f"deg from the start ({s.x}, {s.y}, {math.degrees(s.yaw):.0f} deg); within "
            f"{config.start_position_tolerance} m and {math.degrees(config.start_heading_tolerance):.0f} deg needed")


class ReturnTrip:
    """One drive back from ``start`` (x, y, yaw, stamp); raises :class:`domain.route.NoRoute` if no route
    keeps the robot clear of the world's obstacles."""

    def __init__(self, world: World, config: RunnerConfig, start: tuple[float, float, float, float]) -> None:
        self.world, self.config = world, config
        x, y, _, t = start
        spawn = world.spawn
        self.route = plan_route(world, (x, y), (spawn.x, spawn.y))
        self.t0 = self.last_t = t
        self.began = time.monotonic()
        self.state = "driving"  # driving | arrived | stopped
        self.why = ""
        self.within_since: tuple[float, float, float, float] | None = None  # stamp, x, y, yaw where settling began
        self.start_outside = self._outside(x, y)
        self.start_clearance = world.clearance(x, y)
        self.x, self.y, self.yaw = start[:3]

    @property
    def finished(self) -> bool:
        return self.state != "driving"

    def request(self) -> dict[str, Any]:
        """The agent's control message."""
        s, c = self.world.spawn, self.config
        return {"command": "return", "pose": [s.x, s.y, s.yaw], "path": [list(p) for p in self.route],
                "tolerance": [c.start_position_tolerance, c.start_heading_tolerance], "controller": c.return_controller}

    def _outside(self, x: float, y: float) -> float:
        """How far the centre is outside the bounds shrunk by ``return_margin`` (0 inside)."""
        b, m = self.world.bounds, self.config.return_margin
        return max(0.0, b.xmin + m - x, x - (b.xmax - m), b.ymin + m - y, y - (b.ymax - m))

    def stop(self, why: str) -> None:
        if not self.finished:
            self.state, self.why = "stopped", why

    def on_pose(self, x: float, y: float, yaw: float, t: float) -> None:
        """A decisive pose: arrival, or a guard that stops the drive."""
        if self.finished:
            return
        self.x, self.y, self.yaw, self.last_t = x, y, yaw, max(self.last_t, t)
        rules = self.config.rules
        if self._outside(x, y) > self.start_outside + EDGE_SLACK:
            self.stop(f"left the arena's {self.config.return_margin} m margin at ({x:.2f}, {y:.2f})")
        elif (clearance := self.world.clearance(x, y)) < min(rules.footprint_radius + rules.footprint_margin,
                                                            self.start_clearance - CLOSER_SLACK):
            self.stop(f"came within {clearance:.3f} m of an obstacle at ({x:.2f}, {y:.2f})")
        elif t - self.t0 > self.config.return_timeout:
            self.stop(f"not back after {t - self.t0:.0f} s (limit {self.config.return_timeout} s)")
        elif not_at_start(x, y, yaw, self.world, self.config, "") is None:
            since = self.within_since
            if (since is None or math.hypot(x - since[1], y - since[2]) > STILL
                    or abs(math.remainder(yaw - since[3], math.tau)) > STILL_YAW):
                self.within_since = (t, x, y, yaw)
            elif t - since[0] >= SETTLE:
                self.state = "arrived"
        else:
            self.within_since = None

    def on_unseen(self, unseen: float, lost: bool) -> None:
        """The watchdog: the robot has been unseen for ``unseen`` s of wall clock (``lost``: the tracker says so)."""
        if not self.finished and unseen > self.config.pause_limit:
            self.stop(f"{'the tracker lost the robot' if lost else 'no pose of the robot'} for {unseen:.1f} s")

    def status(self) -> dict[str, Any]:
        """The live ``return`` channel."""
        off, turn = start_offset(self.x, self.y, self.yaw, self.world)
        return {"state": self.state, "why": self.why, "distance": round(off, 3),
                "heading_error_deg": round(math.degrees(turn), 1), "elapsed": round(self.last_t - self.t0, 2),
                "route": [list(p) for p in self.route], "controller": self.config.return_controller}

    def record(self) -> dict[str, Any]:
        """The event log's detail of the finished drive."""
        off, turn = start_offset(self.x, self.y, self.yaw, self.world)
        return {"state": self.state, "why": self.why, "pose": [self.x, self.y, self.yaw], "distance": off,
                "heading_error_deg": math.degrees(turn), "time": self.last_t - self.t0,
                "wall": time.monotonic() - self.began, "waypoints": len(self.route),
                "controller": self.config.return_controller}


__all__ = ["NoRoute", "ReturnTrip", "not_at_start", "start_offset"]
