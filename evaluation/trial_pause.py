"""A trial's pauses: the time the runner could not see the robot, kept out of the trial's clock.

A hiccup of the pose stream (the tracker stalled by a loaded machine, a frame source that skipped, the
tracker losing the marker for a moment) makes the robot hold (the agent holds on stale input, and while the
tracker says "lost"), but it is no reason to lose the trial: the runner pauses it instead and only
interrupts it when the pause lasts longer than ``RunnerConfig.pause_limit``.

A pause is the time the robot was unseen: from the last decisive pose before the gap to the first one that
arrives after it, measured on the wall clock between their arrivals and turned into the robot's clock (the
one the trial's time is measured on) at the rate the trial's pose stamps have run so far (1 for a real robot,
``--speed`` for the simulator). Arrival times, not stamps, mark its end: a tracker that stalled publishes the
frame it held from before the stall first, stamped before the gap. On the robot's clock the pause covers
``[began, began + length]``, the stamps of the last pose before it onwards; :meth:`PauseClock.excluded` is
what :class:`evaluation.trial_watch.TrialWatch` takes off its elapsed time, so the clock stands still while
paused and neither the episode time nor the timeout (500 steps) counts the pause.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass
class Pause:
    began: float  # stamp of the last decisive pose before the gap (robot clock)
    seen_at: float  # time.monotonic() that pose arrived
    noticed_at: float  # time.monotonic() the runner noticed the gap
    why: str  # no_pose | tracking_lost
    at: float  # the trial's elapsed time when it began (s, robot clock)
    wall: float | None = None  # wall-clock seconds the robot was unseen (arrival to arrival)
    length: float | None = None  # the same on the robot's clock

    def record(self) -> dict:
        """The pause as the trial's event log keeps it."""
        return {"at": round(self.at, 3), "paused": round(self.length or 0.0, 3),
                "wall": None if self.wall is None else round(self.wall, 3), "why": self.why}


class PauseClock:
    def __init__(self) -> None:
        self.pauses: list[Pause] = []  # every pause of the trial, the current one last

    @property
    def current(self) -> Pause | None:
        return self.pauses[-1] if self.pauses and self.pauses[-1].length is None else None

    @property
    def paused(self) -> bool:
        return self.current is not None

    def begin(self, last_pose_t: float, seen_at: float, now: float, why: str, at: float) -> Pause:
        """Pause from ``last_pose_t`` (the last decisive pose's stamp, arrived at ``seen_at``), noticed at
        ``now`` (monotonic)."""
        if self.current is not None:
            return self.current
        self.pauses.append(Pause(last_pose_t, seen_at, now, why, at))
        return self.pauses[-1]

    def resume(self, now: float, rate: float) -> Pause:
        """A decisive pose arrived at ``now``: the pause ends, ``rate`` robot seconds per wall second long."""
        pause = self.current
        pause.wall = max(0.0, now - pause.seen_at)
        pause.length = rate * pause.wall
        return pause

    def excluded(self, t: float) -> float:
        """Seconds of robot clock up to stamp ``t`` that do not count: the pauses' parts before ``t``, the
        current one up to ``t`` (so the clock stands still while paused)."""
        total = 0.0
        for pause in self.pauses:
            span = t - pause.began
            total += max(0.0, span if pause.length is None else min(span, pause.length))
        return total

    def total(self) -> float:
        """Seconds of robot clock in finished pauses."""
        return sum(p.length for p in self.pauses if p.length is not None)

    def wall_paused(self, now: float) -> float:
        """Wall-clock seconds since the runner noticed the current pause (0 when not paused)."""
        pause = self.current
        return 0.0 if pause is None else now - pause.noticed_at
