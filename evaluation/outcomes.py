"""The rules for ending a trial, as pure functions (and one small state machine) of what the runner observed.

A trial ends with *success* when the robot centre is within ``goal_radius`` (0.25 m) of the goal, with a
*timeout* once ``timeout`` seconds (100 s = 500 steps of 0.2 s) have passed on the message stamps, and with a
*collision* when

* ``out_of_bounds``: the robot centre leaves the arena (the world's bounds);
* ``footprint``: the robot's footprint (:data:`domain.robot.FOOTPRINT_RADIUS`, widened by ``footprint_margin``
  for the tracker's error) touches or overlaps a wall or obstacle of the world file, judged on the decisive
  pose: ``clearance(world, centre) < footprint_radius + footprint_margin``;
* ``stall``: forward motion was commanded (``cmd_vel`` linear.x > ``stall_speed``) without a break for
  ``stall_time`` seconds of stamp time while the decisive pose moved less than ``stall_distance``: the robot
  pushes against something (an obstacle missing from the world file, or the virtual robot, which freezes on
  contact);
* ``scan_range``: a *valid* laser return (:func:`domain.scan.valid_returns` with the scan's own
  ``range_min``/``range_max``) is shorter than ``collision_range`` (0.12 m). The LDS-01 publishes 0.0 (no
  return) for everything under its 0.12 m minimum, so on a TurtleBot3 this rule cannot fire; it stays for
  scanners that see closer than ``collision_range``. Zero, negative, non-finite and out-of-limits readings are
  "no return", never an obstacle.

As in the simulator's task rules (``domain.task.judge``), a collision wins over an arrival seen in the same
pose, and a timeout only applies when neither happened.
"""

from __future__ import annotations

import math
from typing import Annotated, NamedTuple

import numpy as np
from pydantic import Field

from domain.config import FrozenConfig
from domain.robot import FOOTPRINT_RADIUS, TRACKER_MARGIN, footprint_contact
from domain.scan import valid_returns
from domain.task import TaskConfig
from domain.world import Bounds
from evaluation.models import Outcome

_PAPER = TaskConfig.paper()


Positive = Annotated[float, Field(gt=0)]  # and finite: FrozenConfig refuses NaN and infinity


class TrialRules(FrozenConfig):
    goal_radius: Positive = _PAPER.goal_radius  # m
    collision_range: Positive = _PAPER.collision_distance  # m: a valid laser return shorter than this
    timeout: Positive = _PAPER.max_steps * _PAPER.dt  # s of message-stamp time
    footprint_radius: Positive = FOOTPRINT_RADIUS  # m: the robot's footprint as a disk around its centre
    footprint_margin: float = Field(TRACKER_MARGIN, ge=0)  # m added to the footprint for the decisive pose's error
    stall_speed: Positive = 0.05  # m/s: a commanded linear.x above this is forward motion
    stall_time: Positive = 1.0  # s of stamp time commanding forward without moving: a stall
    stall_distance: Positive = 0.03  # m: moving less than this from where the stall began is not moving
    command_hold: Positive = 0.5  # s a command stays in force (the Burger's and the virtual robot's motor timeout)


class Ending(NamedTuple):
    """Why a trial ends: the outcome and a short machine-readable reason for the event log."""

    outcome: Outcome
    reason: str  # goal_reached | footprint | stall | scan_range | out_of_bounds | timeout | operator_abort ...


GOAL_REACHED = Ending(Outcome.success, "goal_reached")
FOOTPRINT_COLLISION = Ending(Outcome.collision, "footprint")  # the footprint touches the world's geometry
STALL = Ending(Outcome.collision, "stall")  # driving forward without moving
SCAN_COLLISION = Ending(Outcome.collision, "scan_range")
OUT_OF_BOUNDS = Ending(Outcome.collision, "out_of_bounds")
TIMED_OUT = Ending(Outcome.timeout, "timeout")
TRACKING_LOST = Ending(Outcome.interrupted, "tracking_lost")  # the tracker reported the robot lost
NO_POSE = Ending(Outcome.interrupted, "no_pose")  # no pose of the decisive source for a while
AGENT_GONE = Ending(Outcome.interrupted, "agent_gone")  # the agent's liveliness token disappeared
SERVICE_STOPPED = Ending(Outcome.interrupted, "service_stopped")
OPERATOR_ABORT = Ending(Outcome.aborted, "operator_abort")
EMERGENCY_STOP = Ending(Outcome.aborted, "emergency_stop")  # an operator's emergency stop (dashboard, arena stop)


def goal_distance(x: float, y: float, goal: tuple[float, float]) -> float:
    return math.hypot(goal[0] - x, goal[1] - y)


def judge_footprint(rules: TrialRules, clearance: float) -> Ending | None:
    """A collision when a footprint centred ``clearance`` metres from the nearest obstacle surface touches
    or overlaps it, margin included (``clearance < footprint_radius + footprint_margin``)."""
    return FOOTPRINT_COLLISION if footprint_contact(clearance, rules.footprint_radius, rules.footprint_margin) else None


def judge_pose(rules: TrialRules, bounds: Bounds, goal: tuple[float, float], x: float, y: float,
               elapsed: float, clearance: float = math.inf, stalled: bool = False) -> Ending | None:
    """The decision a pose of the robot centre implies, ``elapsed`` seconds after the goal was sent;
    ``clearance``: the centre's distance to the world's nearest obstacle surface (``World.clearance``);
    ``stalled``: the stall rule (:class:`StallWatch`) fired at this pose. Out of bounds, footprint, stall,
    goal, timeout, in that order."""
    if not bounds.contains(x, y):
        return OUT_OF_BOUNDS
    touching = judge_footprint(rules, clearance)
    if touching is not None:
        return touching
    if stalled:
        return STALL
    if goal_distance(x, y, goal) < rules.goal_radius:
        return GOAL_REACHED
    if elapsed >= rules.timeout:
        return TIMED_OUT
    return None


class StallWatch:
    """The stall rule over one trial's commands and poses, both on message-stamp time.

    A run of forward commands (linear.x > ``stall_speed``) lasts while each next command comes within
    ``command_hold`` of the previous one and is forward too; a pose more than ``command_hold`` after the last
    command ends it (the robot's motor timeout has stopped it). During a run the watch keeps an anchor: the
    first pose of the run, moved to the current pose whenever the robot gets ``stall_distance`` or more away
    from it. A pose still within ``stall_distance`` of an anchor set ``stall_time`` or more ago is a stall.
    """

    def __init__(self, rules: TrialRules) -> None:
        self.rules = rules
        self.forward_since: float | None = None  # stamp of the first command of the current forward run
        self.last_command = -math.inf  # stamp of the latest command
        self.anchor: tuple[float, float, float] | None = None  # x, y, stamp

    def on_command(self, v: float, t: float) -> None:
        """A ``cmd_vel`` with linear.x ``v``, stamped ``t``."""
        if not v > self.rules.stall_speed:
            self.forward_since = self.anchor = None
        elif self.forward_since is None or t - self.last_command > self.rules.command_hold:
            self.forward_since, self.anchor = t, None
        self.last_command = max(self.last_command, t)

    def commanding(self, t: float) -> bool:
        """Forward motion is commanded and in force at stamp ``t``."""
        return self.forward_since is not None and t - self.last_command <= self.rules.command_hold

    def stalled_for(self, t: float) -> float:
        """Seconds the robot has been held within ``stall_distance`` while commanded forward (0 if not)."""
        return t - self.anchor[2] if self.anchor is not None and self.commanding(t) else 0.0

    def on_pose(self, x: float, y: float, t: float) -> Ending | None:
        if not self.commanding(t):
            self.anchor = None
            return None
        if self.anchor is None or math.hypot(x - self.anchor[0], y - self.anchor[1]) >= self.rules.stall_distance:
            self.anchor = (x, y, max(t, self.forward_since))  # a pose stamped before the run began counts from it
            return None
        return STALL if t - self.anchor[2] >= self.rules.stall_time else None


def nearest_return(ranges: np.ndarray, range_min: float, range_max: float) -> float:
    """The smallest valid range of a scan (inf when no beam returned)."""
    ranges = np.asarray(ranges)
    valid = ranges[valid_returns(ranges, range_min, range_max)]
    return float(valid.min()) if valid.size else math.inf


def judge_scan(rules: TrialRules, ranges: np.ndarray, range_min: float, range_max: float) -> Ending | None:
    """A collision if any valid range (within the scan's ``range_min``/``range_max``) is below the collision
    range, compared in the scan's own precision (a float32 reading of 0.12 is 0.12, not 0.1199999)."""
    ranges = np.asarray(ranges)
    if not np.issubdtype(ranges.dtype, np.floating):
        ranges = ranges.astype(np.float64)
    valid = ranges[valid_returns(ranges, range_min, range_max)]
    return SCAN_COLLISION if valid.size and valid.min() < valid.dtype.type(rules.collision_range) else None
