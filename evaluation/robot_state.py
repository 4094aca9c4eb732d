"""What the runner knows about one robot between messages, and the checks a trial start makes on it.

Everything here is read and written under the runner's lock; the checks return or raise the sentence the
operator sees (HTTP 409), so each names the robot and what to do.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from domain.world import World
from evaluation.return_drive import ReturnTrip
from evaluation.runner_protocol import RunnerError
from evaluation.trial_watch import TrialWatch
from wire import keys


@dataclass(frozen=True)
class Seen:
    x: float
    y: float
    yaw: float
    t: float  # the message stamp
    received: float  # time.monotonic() on arrival


@dataclass
class RobotState:
    ns: str
    poses: dict[str, Seen] = field(default_factory=dict)  # latest per source: tracker, odom
    tracker_state: str | None = None
    agent_alive: bool = False
    agent_models: tuple[str, ...] = ()  # the models the agent holds, from its status
    watch: TrialWatch | None = None  # the running trial
    starting: bool = False  # a start is being prepared (reset, store)
    confirmed: bool = False  # an operator confirmed the (real) robot is at the start
    reset_t: float | None = None  # stamp of the virtual robot's last reset event
    trip: ReturnTrip | None = None  # the drive back to the start in progress
    halted: str = ""  # the virtual robot stands until reset: "collision" or "out_of_bounds" ("" when it may move)

    @property
    def name(self) -> str:
        return self.ns or "/"

    def idle(self) -> bool:
        """Nothing runs, is being prepared or was confirmed on it: forgetting it loses nothing but its latest
        messages (the runner's LRU map may drop it)."""
        return self.watch is None and not self.starting and not self.confirmed

    def not_ready(self, pose_source: str) -> str | None:
        """Why no trial can run on this robot now (None: it can)."""
        if not self.agent_alive:
            return (f"no agent is alive for robot '{self.name}' (liveliness token {keys.agent_alive(self.ns)}); "
                    "is `arena agent run` running with this namespace?")
        if pose_source == "tracker" and self.tracker_state == "lost":
            return f"the tracker has lost robot '{self.name}'"
        return None

    def check_idle(self, pose_source: str) -> None:
        if self.watch is not None:
            raise RunnerError(f"robot '{self.name}' is running trial {self.watch.trial_id}")
        if self.starting:
            raise RunnerError(f"robot '{self.name}' is being prepared for another trial")
        problem = self.not_ready(pose_source)
        if problem:
            raise RunnerError(problem)

    def fresh_pose(self, source: str, max_age: float) -> Seen:
        seen = self.poses.get(source)
        if seen is None or time.monotonic() - seen.received > max_age:
            raise RunnerError(f"no {source} pose of robot '{self.name}' in the last {max_age} s; is the "
                              f"{'tracker' if source == 'tracker' else 'virtual robot'} running?")
        return seen

    def settled_at(self, source: str, target: tuple[float, float, float], tolerance: float) -> bool:
        """A pose stamped after the last reset event lies within ``tolerance`` of ``target``."""
        seen = self.poses.get(source)
        return (seen is not None and self.reset_t is not None and seen.t > self.reset_t
                and math.hypot(seen.x - target[0], seen.y - target[1]) <= tolerance)


def jittered_spawn(world: World, jitter: tuple[float, float], seed: list[int]) -> tuple[float, float, float]:
    """The world's spawn moved by uniform noise of +-jitter (metres, radians), reproducible from ``seed``."""
    rng = np.random.default_rng(seed)
    dxy, dyaw = jitter
    s = world.spawn
    return (s.x + rng.uniform(-dxy, dxy), s.y + rng.uniform(-dxy, dxy),
            math.remainder(s.yaw + rng.uniform(-dyaw, dyaw), math.tau))
