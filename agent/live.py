"""The live policy: a trained model driving a robot over Zenoh.

:class:`LivePolicy` is the decision logic without any I/O: it keeps the latest scan, pose, goal and tracker
state with their arrival times and turns them into one command. It builds the 26-float state with the
same definitions as the simulator (:func:`domain.scan.observation_ranges` for the ranges,
``domain.task.observe`` for the rest), so training and deployment share one observation.
It holds (zero Twist) when the scan is older than ``max_age`` or the pose older than
``pose_max_age`` seconds of local (monotonic) time, when there is no goal, once the goal is reached, and while the tracker reports
"lost". It refuses goals outside ``goal_bounds`` (and non-finite ones), keeping the goal it had: a goal at
(1e308, 1e308) would otherwise be driven towards, in circles, forever. Freshness is judged by arrival time,
not message stamps, so clock offsets between machines and a simulator running faster than real time cannot
make stale data look fresh.

:class:`AgentNode` wires it to Zenoh (``arena agent run``).
"""

from __future__ import annotations

import logging
import math
import threading
import time
from dataclasses import dataclass

import numpy as np
import torch

from agent.model_file import QModel, check_model, reduction_of
from domain.scan import observation_ranges
from domain.task import observe
from domain.world import Bounds
from wire.codecs import Pose2DStamped, Scan

log = logging.getLogger(__name__)

# Where a goal may lie when the agent is given no world: the agent learns its world from nobody (the model's
# training world need not be the one it drives in), and no indoor arena reaches 100 m from the map origin.
GOAL_BOUNDS = Bounds(xmin=-100.0, xmax=100.0, ymin=-100.0, ymax=100.0)


@dataclass(frozen=True)
class Decision:
    linear: float
    angular: float
    state: str               # "driving" or "holding"
    reason: str              # why holding ("" while driving)
    action: int | None = None
    distance: float | None = None
    pose_stamp: float | None = None  # capture stamp of the pose it was decided on (the tracker's frame, the odom's)
    scan_stamp: float | None = None  # header stamp of the scan it was decided on

    @property
    def holding(self) -> bool:
        return self.state == "holding"


def observed_ranges(scan: Scan, reduction: str = "beam") -> np.ndarray:
    """The 24 ranges the policy observes: :func:`domain.scan.observation_ranges` with the scan's own
    ``angle_min``, ``angle_increment``, ``range_min`` and ``range_max`` (so a 0.0, inf or NaN reading, or one
    outside the scan's limits, is no return and reads 3.5 m, as in training) and the model's reduction."""
    return observation_ranges(scan.ranges, scan.angle_min, scan.angle_increment, scan.range_min, scan.range_max,
                              reduction)


def state_vector(scan: Scan, pose: tuple[float, float, float], goal: tuple[float, float],
                 reduction: str = "beam") -> np.ndarray:
    """The 26-float observation (1, 26), exactly as the batched env builds it."""
    return observe(observed_ranges(scan, reduction)[None], np.array([pose], dtype=float),
                   np.array([goal], dtype=float))


class LivePolicy:
    """Thread-safe holder of the latest inputs; :meth:`decide` is called on every new scan."""

    def __init__(self, model: QModel, task, max_age: float = 0.5, use_tracker: bool = True, clock=time.monotonic,
                 goal_bounds: Bounds = GOAL_BOUNDS, pose_max_age: float | None = None):
        check_model(model, task)
        self.model, self.task, self.max_age, self.use_tracker, self.clock = model, task, max_age, use_tracker, clock
        self.pose_max_age = max_age if pose_max_age is None else pose_max_age  # poses come at 30 Hz, scans at 5
        self.goal_bounds = goal_bounds
        self.reduction = reduction_of(model)
        self._lock = threading.Lock()
        self.scan: tuple[float, Scan] | None = None
        self.pose: tuple[float, tuple[float, float, float], float | None] | None = None  # arrival, pose, stamp
        self.goal: tuple[float, float] | None = None
        self.goal_reached = False
        self.tracker_lost = False
        self.rejected_goals = 0
        self.goal_refusal: str | None = None  # why the last refused goal was refused
        self.rejected_scans = 0
        self.stalled = False  # the goal was dropped after this process stalled; holding until the next one

    # --- inputs (called from Zenoh callback threads) -------------------------------------------------
    def on_scan(self, scan: Scan) -> None:
        """Keep a scan; one without a usable beam spacing (it cannot be indexed) or with unusable range limits
        (non-finite, negative, or ``range_max <= range_min``: every reading would count as no return, which
        reads as free space) is counted and dropped."""
        usable = (bool(scan.angle_increment) and math.isfinite(scan.range_min) and math.isfinite(scan.range_max)
                  and 0 <= scan.range_min < scan.range_max)
        with self._lock:
            if not usable:
                self.rejected_scans += 1
                return
            self.scan = (self.clock(), scan)

    def on_pose(self, x: float, y: float, yaw: float, stamp: float | None = None) -> None:
        """Keep a pose; ``stamp`` (its capture time) only travels on with the decisions made on it."""
        with self._lock:
            self.pose = (self.clock(), (x, y, yaw), stamp)

    def on_goal(self, goal: Pose2DStamped) -> bool:
        """Accept a goal; one with an empty frame, a non-finite position or outside ``goal_bounds`` is refused
        (returns False), the reason logged and kept in ``goal_refusal``."""
        b = self.goal_bounds
        if not goal.frame_id.strip() or not (math.isfinite(goal.x) and math.isfinite(goal.y)):
            why = f"goal ({goal.x}, {goal.y}) in frame {goal.frame_id!r}: needs a frame and finite coordinates"
        elif not b.contains(goal.x, goal.y):
            why = (f"goal ({goal.x:.6g}, {goal.y:.6g}) is outside the bounds x {b.xmin:g}..{b.xmax:g}, "
                   f"y {b.ymin:g}..{b.ymax:g} m")
        else:
            why = None
        if why:
            self.refuse(why)
            return False
        with self._lock:
            self.goal, self.goal_reached, self.stalled = (goal.x, goal.y), False, False
        log.info("new goal (%.2f, %.2f) in frame %s", goal.x, goal.y, goal.frame_id)
        return True

    def refuse(self, why: str) -> None:
        """Count and log a refused goal (or return request), keeping why in ``goal_refusal``."""
        with self._lock:
            self.rejected_goals += 1
            self.goal_refusal = why
        log.warning("refused %s", why)

    def on_control(self, command: dict) -> bool:
        """``{"command": "stop"}`` (from the evaluation service): drop the goal and hold until the next one.
        Anything else is ignored (returns False)."""
        if not (isinstance(command, dict) and command.get("command") == "stop"):
            return False
        with self._lock:
            self.goal, self.goal_reached, self.stalled = None, False, False
        log.info("stop requested: holding until the next goal")
        return True

    def use(self, model: QModel) -> None:
        """Drive with ``model`` from now on (checked against the same task rules). The goal is dropped, as
        a stop drops it, so no goal is ever driven by two models: the next goal starts with this one."""
        check_model(model, self.task)
        with self._lock:
            self.model, self.reduction = model, reduction_of(model)
            self.goal, self.goal_reached = None, False
        log.info("now driving with %s", model.source or "the given model")

    def on_stall(self, seconds: float) -> None:
        """This process did not run for ``seconds`` (SIGSTOP, swapping, a debugger): the robot has stopped on its
        motor timeout, and the service may have ended the trial or stopped the robot meanwhile, its stop still
        queued behind the scans that came in. Drop the goal and hold until a new one (the service sends the
        goal again if its trial still runs)."""
        with self._lock:
            if self.goal is None:
                return
            self.goal, self.goal_reached, self.stalled = None, False, True
        log.warning("did not run for %.2f s: goal dropped, holding until the next goal", seconds)

    def on_tracker_status(self, status: dict) -> None:
        state = status.get("state") if isinstance(status, dict) else None
        if state in ("lost", "tracking"):
            with self._lock:
                self.tracker_lost = state == "lost"

    def pose_now(self) -> tuple[tuple[float, float, float] | None, str]:
        """The latest pose if it may be driven on (fresh, the tracker not lost), else None and why not: what
        the return drive (:mod:`agent.return_drive`), which needs no scan, steers by."""
        now = self.clock()
        with self._lock:
            if self.use_tracker and self.tracker_lost:
                return None, "tracker lost"
            if self.pose is None or now - self.pose[0] > self.pose_max_age:
                return None, "no pose" if self.pose is None else "pose stale"
            return self.pose[1], ""

    def stale(self) -> bool:
        """An input that :meth:`decide` drives on has gone stale (or the tracker lost the robot) since it was
        fresh: the watchdog re-decides at once instead of waiting for the next scan."""
        now = self.clock()
        with self._lock:
            return ((self.use_tracker and self.tracker_lost)
                    or self.scan is not None and now - self.scan[0] > self.max_age
                    or self.pose is not None and now - self.pose[0] > self.pose_max_age)

    # --- the decision ----------------------------------------------------------------------------------
    def decide(self) -> Decision:
        """The command for the inputs held now; it names the stamps of the scan and pose it saw."""
        now = self.clock()
        with self._lock:
            scan, pose, goal, model, reduction = self.scan, self.pose, self.goal, self.model, self.reduction
            stamps = {"pose_stamp": pose[2] if pose else None, "scan_stamp": scan[1].t if scan else None}

            def hold(reason: str, distance: float | None = None) -> Decision:
                return Decision(0.0, 0.0, "holding", reason, None, distance, **stamps)

            if goal is None:
                return hold("stalled" if self.stalled else "no goal")
            if self.use_tracker and self.tracker_lost:
                return hold("tracker lost")
            if scan is None or now - scan[0] > self.max_age:
                return hold("no scan" if scan is None else "scan stale")
            if pose is None or now - pose[0] > self.pose_max_age:
                return hold("no pose" if pose is None else "pose stale")
            distance = math.hypot(goal[0] - pose[1][0], goal[1] - pose[1][1])
            if self.goal_reached or distance < self.task.goal_radius:
                self.goal_reached = True
                return hold("goal reached", distance)
        obs = state_vector(scan[1], pose[1], goal, reduction)
        with torch.inference_mode():
            action = int(model.network(torch.from_numpy(obs)).argmax(dim=1)[0])
        return Decision(self.task.linear_speed, self.task.actions[action], "driving", "", action, distance, **stamps)
