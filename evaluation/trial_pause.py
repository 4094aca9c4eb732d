"""A trial's pauses: the time the runner could not see the robot, kept out of the trial's clock.

A hiccup of the pose stream (the tracker stalled by a loaded machine, a frame source that skipped, the
tracker losing the marker for a moment) makes the robot hold (the agent holds on stale input, and while the
tracker says "lost"), but it is no reason to lose the trial: the runner pauses it instead and only
interrupts it when the pause lasts longer than ``RunnerConfig.pause_limit``.

A pause runs from the stamp of the last decisive pose before the gap to the stamp of the first fresh one
after it, on the robot's own clock (the clock the trial's time is measured on). While paused the trial's
clock stands still: :meth:`PauseClock.excluded` is what :class:`evaluation.trial_watch.TrialWatch` takes off
its elapsed time, so neither the episode time nor the timeout (500 steps) counts the pause. Each pause keeps
its wall-clock length too (what the operator lived through).
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass
class Pause:
    began: float  # stamp of the last decisive pose before the gap (robot clock)
    wall_began: float  # time.monotonic() when the runner noticed
    why: str  # no_pose | tracking_lost
    at: float  # the trial's elapsed time when it began (s, robot clock)
    ended: float | None = None  # stamp of the first fresh pose after it
    wall: float | None = None  # wall-clock seconds from noticing to that pose

    @property
    def length(self) -> float:
        return 0.0 if self.ended is None else max(0.0, self.ended - self.began)

    def record(self) -> dict:
        """The pause as the trial's event log keeps it."""
        return {"at": round(self.at, 3), "paused": round(self.length, 3),
                "wall": None if self.wall is None else round(self.wall, 3), "why": self.why}


class PauseClock:
    def __init__(self) -> None:
        self.pauses: list[Pause] = []  # every pause of the trial, the current one last
        self.total = 0.0  # s of robot clock in finished pauses

    @property
    def current(self) -> Pause | None:
        return self.pauses[-1] if self.pauses and self.pauses[-1].ended is None else None

    @property
    def paused(self) -> bool:
        return self.current is not None

    def begin(self, last_pose_t: float, now: float, why: str, at: float) -> Pause:
        """Pause from ``last_pose_t`` (the last decisive pose's stamp), noticed at ``now`` (monotonic)."""
        if self.current is not None:
            return self.current
        self.pauses.append(Pause(last_pose_t, now, why, at))
        return self.pauses[-1]

    def resume(self, t: float, now: float) -> Pause:
        """A fresh decisive pose stamped ``t`` arrived at ``now``: the pause ends there."""
        pause = self.current
        pause.ended, pause.wall = max(t, pause.began), now - pause.wall_began
        self.total += pause.length
        return pause

    def excluded(self, t: float) -> float:
        """Seconds of robot clock up to stamp ``t`` that do not count: the finished pauses, and the current one
        up to ``t`` (so the clock stands still while paused)."""
        pause = self.current
        return self.total + (max(0.0, t - pause.began) if pause is not None else 0.0)

    def wall_paused(self, now: float) -> float:
        """Wall-clock seconds the current pause has lasted (0 when not paused)."""
        pause = self.current
        return 0.0 if pause is None else now - pause.wall_began
