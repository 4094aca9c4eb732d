"""One running trial as the runner follows it: the clock, the path so far and the decision rules.

The clock starts at ``t0``, the stamp of the robot's latest pose when the goal was sent, and runs on the
stamps of the robot's own messages (the simulator's clock under ``--speed``), so episode times are in
simulated seconds. Messages stamped before ``t0`` (in flight from before the goal, or from before a reset)
are ignored: they say nothing about this trial.

Each decisive pose is judged with its clearance from the world's geometry (the footprint rule) and, with the
commands seen so far, by the stall rule; each scan by the scan rule (:mod:`evaluation.outcomes`). Success,
collision and timeout are decided here and nowhere else (the runner adds only the interruptions), so a stream
replayed through a watch (``bench/collisions.py``) is decided as the live service would decide it.

With ``trust`` rules (the runner always gives them; a replay of a known stream need not) each pose is first
vetted (:mod:`evaluation.pose_trust`): :meth:`TrialWatch.refuse` turns away moves no Burger could make, and a
goal reached by the decisive pose counts only when the other source, if the robot has one in this trial,
agrees. What was refused goes into the trial's event log (:meth:`TrialWatch.trust_events`).

While the runner cannot see the robot the trial is paused (:mod:`evaluation.trial_pause`): its clock stands
still, so episode time and the timeout leave the pauses out; they are reported beside it (``paused_time``).
"""

from __future__ import annotations

import math

import numpy as np

from domain.json_safe import finite
from domain.world import World
from evaluation.outcomes import (
    GOAL_REACHED,
    STALL,
    Ending,
    StallWatch,
    TrialRules,
    goal_distance,
    judge_pose,
    judge_scan,
    nearest_return,
)
from evaluation.pose_trust import Accepted, PoseGate, TrustRules, disagreement
from evaluation.schemas import TrialOut
from evaluation.trial_pause import Pause, PauseClock

EVENTS_KEPT = 10  # refused poses listed one by one in the event log; the rest are counted


class TrialWatch:
    def __init__(self, trial: TrialOut, namespace: str, world: World, rules: TrialRules, t0: float,
                 start_xy: tuple[float, float], sim: bool, *, trust: TrustRules | None = None,
                 decisive: str = "tracker", references: dict[str, Accepted] | None = None) -> None:
        self.trial, self.ns, self.world, self.rules = trial, namespace, world, rules
        self.goal = (trial.goal.x, trial.goal.y)
        self.t0 = self.last_t = self.last_pose_t = t0
        self.first_seen: tuple[float, float] | None = None  # (stamp, monotonic arrival) of the first decisive pose
        self.last_seen = 0.0  # monotonic arrival of the latest decisive pose
        self.sim = sim  # the robot is a virtual one (reset by the runner)
        self.path: list[tuple[float, float]] = [start_xy]
        self.n_commands = 0
        self.nearest = math.inf  # smallest valid laser range seen
        self.clearance = math.inf  # of the latest decisive pose: centre to the nearest obstacle surface
        self.min_clearance = world.clearance(*start_xy)  # over the path so far
        self.stall = StallWatch(rules)
        self.ending: Ending | None = None
        self.trust, self.decisive = trust, decisive
        self.gates = {source: PoseGate(trust, (references or {}).get(source))
                      for source in ("tracker", "odom")} if trust is not None else {}
        self.refused: list[dict] = []  # the first EVENTS_KEPT refused poses and unconfirmed arrivals
        self.n_refused = self.n_unconfirmed = 0
        self.pauses = PauseClock()

    @property
    def trial_id(self) -> int:
        return self.trial.id

    def elapsed(self, t: float | None = None) -> float:
        """Seconds of robot clock since ``t0`` up to stamp ``t`` (default: the latest), pauses left out."""
        t = self.last_t if t is None else t
        return max(0.0, t - self.t0 - self.pauses.excluded(t))

    @property
    def paused(self) -> bool:
        return self.pauses.paused

    def pause(self, why: str, now: float) -> Pause:
        """The decisive pose went stale (or the tracker lost the robot), noticed at ``now`` (monotonic): the
        clock stops at the last decisive pose."""
        return self.pauses.begin(self.last_pose_t, self.last_seen or now, now, why, self.elapsed(self.last_pose_t))

    def resume(self, now: float) -> Pause:
        """A decisive pose arrived at ``now`` (monotonic): the clock runs on; returns the finished pause."""
        return self.pauses.resume(now, self.clock_rate())

    def clock_rate(self) -> float:
        """Robot seconds per wall second, from the trial's decisive poses (1 until 0.3 s of them are seen)."""
        if self.first_seen is None or self.last_seen - self.first_seen[1] < 0.3:
            return 1.0
        return min(50.0, max(0.02, (self.last_pose_t - self.first_seen[0]) / (self.last_seen - self.first_seen[1])))

    def paused_time(self) -> float:
        """Seconds of robot clock the trial was paused (a pause still running counts up to the latest stamp)."""
        return self.pauses.excluded(self.last_t)

    def refuse(self, source: str, x: float, y: float, yaw: float, t: float, received: float) -> str | None:
        """Vet a pose of ``source`` stamped at or after ``t0``: why it is refused (logged for the event log),
        or None, and then it is this source's latest believed pose."""
        gate = self.gates.get(source)
        if gate is None:
            return None
        why = gate.refuse(x, y, t, received)
        if why is None:
            gate.accept(x, y, yaw, t, received)
            return None
        self.n_refused += 1
        self._keep({"kind": "pose_refused", "source": source, "x": x, "y": y, "t": t, "why": why})
        return why

    def _keep(self, event: dict) -> None:
        if len(self.refused) < EVENTS_KEPT:
            self.refused.append(event)

    def on_pose(self, x: float, y: float, t: float, received: float = 0.0) -> Ending | None:
        """A (vetted) pose of the followed source, arrived at ``received`` (monotonic); returns the trial's
        ending if this pose decides it: out of bounds, footprint, stall, goal, timeout, in that order."""
        if t < self.t0:
            return None
        self.last_t, self.last_pose_t = max(self.last_t, t), max(self.last_pose_t, t)
        if not self.paused:  # (a pose that ends a pause arrives after it; the runner resumes first)
            self.last_seen = received
            self.first_seen = self.first_seen or (t, received)
        self.path.append((x, y))
        self.clearance = self.world.clearance(x, y)
        self.min_clearance = min(self.min_clearance, self.clearance)
        stalled = self.stall.on_pose(x, y, t) is not None
        ending = judge_pose(self.rules, self.world.bounds, self.goal, x, y, self.elapsed(t), self.clearance, stalled)
        if ending == GOAL_REACHED and self.gates:
            other = self.gates["odom" if self.decisive == "tracker" else "tracker"]
            why = disagreement(self.trust, self.gates[self.decisive], other, received)
            if why is not None:
                self.n_unconfirmed += 1
                self._keep({"kind": "arrival_unconfirmed", "x": x, "y": y, "t": t, "why": why})
                return None
        return ending

    def trust_events(self) -> tuple[list[tuple[str, dict]], dict[str, int]]:
        """The event-log entries of what was not believed, and its counts for the trial's closing detail."""
        events = [(e["kind"], {k: v for k, v in e.items() if k != "kind"}) for e in self.refused]
        events += [("trial_paused", p.record()) for p in self.pauses.pauses]
        counts = {"refused_poses": self.n_refused, "unconfirmed_arrivals": self.n_unconfirmed,
                  "pauses": len(self.pauses.pauses)}
        return events, {k: v for k, v in counts.items() if v}

    def on_scan(self, ranges: np.ndarray, t: float, range_min: float, range_max: float) -> Ending | None:
        """A scan (its ranges and the LaserScan's own ``range_min``/``range_max``)."""
        if t < self.t0:
            return None
        self.last_t = max(self.last_t, t)
        self.nearest = min(self.nearest, nearest_return(ranges, range_min, range_max))
        return judge_scan(self.rules, ranges, range_min, range_max)

    def on_command(self, v: float, w: float) -> None:
        """A ``cmd_vel`` (linear.x ``v``, angular.z ``w``), stamped with the latest message time."""
        self.n_commands += 1
        self.stall.on_command(v, self.last_t)

    def end_detail(self, ending: Ending) -> dict:
        """What the event log keeps with ``ending``, decided by the latest pose."""
        detail = {"goal_distance": self.goal_distance(),
                  "clearance": finite(self.clearance)}
        if ending == STALL:
            detail["stalled_for"] = self.stall.stalled_for(self.last_t)
        return detail

    def goal_distance(self) -> float:
        return goal_distance(*self.path[-1], self.goal)

    def metrics(self) -> dict[str, float | int | None]:
        """The trial's figures for the store: time on the stamps, path length and clearance of the followed
        pose (robot centre to the nearest obstacle surface, from the world's geometry)."""
        xy = np.asarray(self.path, dtype=np.float64)
        length = float(np.hypot(*np.diff(xy, axis=0).T).sum()) if len(xy) > 1 else 0.0
        clearance = self.min_clearance
        return {"episode_time": self.elapsed(), "paused_time": self.paused_time(), "path_length": length,
                "min_clearance": finite(clearance),  # None: a world with no obstacles
                "n_commands": self.n_commands}

    def live(self) -> dict:
        """What travels with each live pose while the trial runs."""
        return {"trial_id": self.trial.id, "elapsed": self.elapsed(), "goal_distance": self.goal_distance()}

    def status(self) -> dict:
        """What the live view shows of the trial."""
        return {"trial_id": self.trial.id, "session_id": self.trial.session_id, "goal_index": self.trial.goal_index,
                "repetition": self.trial.repetition, "model_id": self.trial.model_id,
                "algorithm": self.trial.algorithm, "goal": list(self.goal), "timeout": self.rules.timeout,
                "elapsed": self.elapsed(), "goal_distance": self.goal_distance(), "n_commands": self.n_commands,
                "paused": self.paused, "paused_time": self.paused_time(),
                "state": "running" if self.ending is None else "finished",
                "outcome": None if self.ending is None else self.ending.outcome.value,
                "reason": None if self.ending is None else self.ending.reason}
