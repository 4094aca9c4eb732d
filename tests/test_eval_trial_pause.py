"""A trial's pauses: the clock stands still while the runner cannot see the robot, the timeout leaves pauses
out, and each pause is kept with its length."""

from __future__ import annotations

import numpy as np
import pytest

from domain.world import load_world
from evaluation.outcomes import GOAL_REACHED, TIMED_OUT, TrialRules
from evaluation.schemas import Point, Pose, TrialOut
from evaluation.store import now
from evaluation.trial_pause import PauseClock
from evaluation.trial_watch import TrialWatch

T0 = 100.0


def _watch(timeout: float = 100.0) -> TrialWatch:
    trial = TrialOut(id=1, session_id=1, world="stage1", algorithm="ddqn", goal_index=0, goal=Point(x=1.5, y=0.0),
                     repetition=0, start=Pose(x=0, y=0), started_at=now(), ended_at=None, outcome=None,
                     auto_outcome=None, override_reason=None, episode_time=None, path_length=None,
                     min_clearance=None, n_commands=None, shortest_path=None)
    return TrialWatch(trial, "tb3_1", load_world("stage1"), TrialRules(timeout=timeout), T0, (0.0, 0.0), True)


def test_the_clock_stands_still_from_the_last_pose_until_fresh_ones_come():
    watch = _watch()
    watch.on_pose(0.1, 0.0, T0 + 1.0)
    pause = watch.pause("no_pose", now=50.0)
    assert watch.paused and pause.at == pytest.approx(1.0)
    for t in (T0 + 1.5, T0 + 2.5, T0 + 3.5):  # the robot's scans keep coming while its pose does not
        watch.on_scan(np.full(360, 2.0), t, 0.12, 3.5)
        assert watch.elapsed() == pytest.approx(1.0), "the clock must not run while paused"
    done = watch.resume(T0 + 4.0, now=53.2)
    assert not watch.paused and done.length == pytest.approx(3.0) and done.wall == pytest.approx(3.2)
    watch.on_pose(0.2, 0.0, T0 + 4.0)
    assert watch.elapsed() == pytest.approx(1.0), "the clock runs on from where it stopped"
    watch.on_pose(0.3, 0.0, T0 + 5.0)
    m = watch.metrics()
    assert m["episode_time"] == pytest.approx(2.0) and m["paused_time"] == pytest.approx(3.0)
    events, counts = watch.trust_events()
    assert events == [("trial_paused", {"at": 1.0, "paused": 3.0, "wall": 3.2, "why": "no_pose"})]
    assert counts == {"pauses": 1}
    assert watch.status()["paused"] is False and watch.status()["paused_time"] == pytest.approx(3.0)


def test_the_timeout_leaves_the_pauses_out():
    watch = _watch(timeout=3.0)
    assert watch.on_pose(0.1, 0.0, T0 + 2.0) is None
    watch.pause("tracking_lost", now=0.0)
    watch.resume(T0 + 12.0, now=10.0)  # 10 s unseen
    assert watch.on_pose(0.1, 0.0, T0 + 12.0) is None, "2 s of trial time, not 12: no timeout"
    assert watch.on_pose(0.1, 0.0, T0 + 12.9) is None
    assert watch.on_pose(0.1, 0.0, T0 + 13.0) == TIMED_OUT
    assert watch.metrics()["episode_time"] == pytest.approx(3.0)


def test_an_arrival_after_a_pause_is_timed_without_it_and_pauses_add_up():
    watch = _watch()
    for k, (x, t) in enumerate([(0.3, 1.0), (0.6, 3.0)]):
        watch.on_pose(x, 0.0, T0 + t)
        watch.pause("no_pose", now=float(k))
        watch.resume(T0 + t + 1.5, now=k + 1.5)
    assert watch.on_pose(1.4, 0.0, T0 + 6.0) == GOAL_REACHED
    assert watch.metrics()["episode_time"] == pytest.approx(3.0)
    assert watch.metrics()["paused_time"] == pytest.approx(3.0)
    assert [e[1]["at"] for e in watch.trust_events()[0]] == [1.0, 1.5]


def test_a_pause_still_running_counts_up_to_the_latest_stamp():
    watch = _watch()
    watch.on_pose(0.1, 0.0, T0 + 1.0)
    watch.pause("no_pose", now=0.0)
    watch.on_scan(np.full(360, 2.0), T0 + 4.0, 0.12, 3.5)
    assert watch.paused_time() == pytest.approx(3.0) and watch.metrics()["episode_time"] == pytest.approx(1.0)
    [(_, record)] = watch.trust_events()[0]
    assert record["paused"] == 0.0 and record["wall"] is None, "an unfinished pause has no end to measure"


def test_pausing_twice_is_one_pause_and_wall_time_is_measured():
    clock = PauseClock()
    first = clock.begin(10.0, now=5.0, why="no_pose", at=2.0)
    assert clock.begin(11.0, now=6.0, why="tracking_lost", at=3.0) is first
    assert clock.wall_paused(7.5) == pytest.approx(2.5)
    clock.resume(12.0, now=8.0)
    assert clock.wall_paused(9.0) == 0.0 and clock.total == pytest.approx(2.0)
