"""A trial's pauses: the clock stands still while the runner cannot see the robot, the timeout leaves pauses
out, and each pause is kept with its length, on the wall clock and the robot's."""

from __future__ import annotations

import numpy as np
import pytest

from domain.world import load_world
from evaluation.outcomes import GOAL_REACHED, TIMED_OUT, TrialRules
from evaluation.schemas import Point, Pose, TrialOut
from evaluation.store import now
from evaluation.trial_pause import PauseClock
from evaluation.trial_watch import TrialWatch

T0, W0 = 100.0, 5000.0  # the robot's clock and the wall clock (monotonic) as the trial starts


def _watch(timeout: float = 100.0) -> TrialWatch:
    trial = TrialOut(id=1, session_id=1, world="stage1", algorithm="ddqn", goal_index=0, goal=Point(x=1.5, y=0.0),
                     repetition=0, start=Pose(x=0, y=0), started_at=now(), ended_at=None, outcome=None,
                     auto_outcome=None, override_reason=None, episode_time=None, path_length=None,
                     min_clearance=None, n_commands=None, shortest_path=None)
    return TrialWatch(trial, "tb3_1", load_world("stage1"), TrialRules(timeout=timeout), T0, (0.0, 0.0), True)


def _pose(watch: TrialWatch, x: float, t: float, speed: float = 1.0):
    """A pose stamped ``T0 + t``, arriving ``t / speed`` wall seconds into the trial."""
    return watch.on_pose(x, 0.0, T0 + t, W0 + t / speed)


def test_the_clock_stands_still_from_the_last_pose_until_fresh_ones_come():
    watch = _watch()
    _pose(watch, 0.0, 0.0)
    _pose(watch, 0.1, 1.0)
    pause = watch.pause("no_pose", now=W0 + 1.5)
    assert watch.paused and pause.at == pytest.approx(1.0)
    for t in (1.5, 2.5, 3.5):  # the robot's scans keep coming while its pose does not
        watch.on_scan(np.full(360, 2.0), T0 + t, 0.12, 3.5)
        assert watch.elapsed() == pytest.approx(1.0), "the clock must not run while paused"
    done = watch.resume(now=W0 + 4.0)
    assert not watch.paused and done.wall == pytest.approx(3.0) and done.length == pytest.approx(3.0)
    _pose(watch, 0.2, 4.0)
    assert watch.elapsed() == pytest.approx(1.0), "the clock runs on from where it stopped"
    _pose(watch, 0.3, 5.0)
    m = watch.metrics()
    assert m["episode_time"] == pytest.approx(2.0) and m["paused_time"] == pytest.approx(3.0)
    events, counts = watch.trust_events()
    assert events == [("trial_paused", {"at": 1.0, "paused": 3.0, "wall": 3.0, "why": "no_pose"})]
    assert counts == {"pauses": 1}
    assert watch.status()["paused"] is False and watch.status()["paused_time"] == pytest.approx(3.0)


def test_a_stalled_trackers_first_pose_stamped_before_the_gap_does_not_shorten_the_pause():
    """A tracker that stalled publishes the frame it held from before the stall first: its stamp says nothing
    about how long the robot was unseen, its arrival does."""
    watch = _watch()
    _pose(watch, 0.0, 0.0)
    _pose(watch, 0.1, 1.0)
    watch.pause("no_pose", now=W0 + 1.5)
    watch.resume(now=W0 + 2.5)  # 1.5 s unseen ...
    watch.on_pose(0.1, 0.0, T0 + 1.033, W0 + 2.5)  # ... then the held frame, stamped before the gap
    assert watch.elapsed() == pytest.approx(1.0)
    watch.on_pose(0.1, 0.0, T0 + 2.6, W0 + 2.6)
    assert watch.elapsed() == pytest.approx(1.1) and watch.paused_time() == pytest.approx(1.5)


def test_the_pause_is_on_the_robots_clock_at_the_rate_its_stamps_run():
    watch = _watch()
    for t in (0.0, 1.0, 2.0, 4.0):  # the simulator at --speed 2
        _pose(watch, 0.1 * t, t, speed=2.0)
    watch.pause("no_pose", now=W0 + 2.5)
    done = watch.resume(now=W0 + 3.0)  # unseen 1 s of wall clock: 2 s of robot time
    assert done.wall == pytest.approx(1.0) and done.length == pytest.approx(2.0)


def test_the_timeout_leaves_the_pauses_out():
    watch = _watch(timeout=3.0)
    assert _pose(watch, 0.1, 2.0) is None
    watch.pause("tracking_lost", now=W0 + 2.5)
    watch.resume(now=W0 + 12.0)  # 10 s unseen
    assert _pose(watch, 0.1, 12.0) is None, "2 s of trial time, not 12: no timeout"
    assert _pose(watch, 0.1, 12.9) is None
    assert _pose(watch, 0.1, 13.0) == TIMED_OUT
    assert watch.metrics()["episode_time"] == pytest.approx(3.0)


def test_an_arrival_after_pauses_is_timed_without_them_and_pauses_add_up():
    watch = _watch()
    for x, t in [(0.3, 1.0), (0.6, 3.0)]:
        _pose(watch, x, t)
        watch.pause("no_pose", now=W0 + t + 0.5)
        watch.resume(now=W0 + t + 1.5)
    assert _pose(watch, 1.4, 6.0) == GOAL_REACHED
    assert watch.metrics()["episode_time"] == pytest.approx(3.0)
    assert watch.metrics()["paused_time"] == pytest.approx(3.0)
    assert [e[1]["at"] for e in watch.trust_events()[0]] == [1.0, 1.5]


def test_a_pause_still_running_counts_up_to_the_latest_stamp():
    watch = _watch()
    _pose(watch, 0.1, 1.0)
    watch.pause("no_pose", now=W0 + 1.5)
    watch.on_scan(np.full(360, 2.0), T0 + 4.0, 0.12, 3.5)
    assert watch.paused_time() == pytest.approx(3.0) and watch.metrics()["episode_time"] == pytest.approx(1.0)
    [(_, record)] = watch.trust_events()[0]
    assert record["paused"] == 0.0 and record["wall"] is None, "an unfinished pause has no end to measure"


def test_pausing_twice_is_one_pause_and_the_wall_clock_counts_from_noticing():
    clock = PauseClock()
    first = clock.begin(10.0, seen_at=4.5, now=5.0, why="no_pose", at=2.0)
    assert clock.begin(11.0, seen_at=5.5, now=6.0, why="tracking_lost", at=3.0) is first
    assert clock.wall_paused(7.5) == pytest.approx(2.5)
    clock.resume(now=8.0, rate=1.0)
    assert clock.wall_paused(9.0) == 0.0 and clock.total() == pytest.approx(3.5)
