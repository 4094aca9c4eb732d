"""The battery's thresholds (warn, pause, hysteresis, windowed mean), the virtual robot's draining pack, and a
session's stored pause: no trial opens while paused, resume lifts it."""

from __future__ import annotations

import pytest

from evaluation.battery import BatteryMonitor, BatteryRules
from evaluation.errors import Conflict
from evaluation.schemas import Plan, Point, Pose, SessionCreate, Slot
from evaluation.session_pause import EMERGENCY_STOP
from sim.battery import Battery as Pack
from sim.battery import BatteryModel
from wire.codecs import Battery

RULES = BatteryRules()  # warn 11.5 V, pause 11.2 V, 1 s window, 0.1 V hysteresis


def _feed(monitor: BatteryMonitor, volts: list[float], t0: float = 0.0, period: float = 0.2) -> list:
    return [monitor.update("tb3_1", Battery(v, None, None, t0 + i * period))[0] for i, v in enumerate(volts)]


def test_a_falling_voltage_warns_once_then_pauses_once_on_the_windowed_mean():
    monitor = BatteryMonitor(RULES)
    levels = _feed(monitor, [12.0, 11.8, 11.6, 11.45, 11.45, 11.4, 11.35, 11.3, 11.2, 11.1, 11.1, 11.1, 11.1, 11.0])
    assert levels.count("warn") == 1 and levels.count("pause") == 1
    assert levels.index("warn") < levels.index("pause")
    # the mean over the last second decides, not the first reading under a threshold (index 3 for 11.5 V)
    assert levels.index("warn") == 7  # mean of 11.6 ... 11.3 = 11.425 V
    assert levels.index("pause") == 11  # mean of 11.35 ... 11.1 = 11.19 V
    assert monitor.voltage("tb3_1") == pytest.approx(sum([11.2, 11.1, 11.1, 11.1, 11.1, 11.0]) / 6)


def test_one_sagging_reading_under_load_is_not_a_flat_battery():
    monitor = BatteryMonitor(RULES)
    assert _feed(monitor, [11.9, 11.9, 11.9, 11.9, 11.9, 10.9, 11.9, 11.9]) == [None] * 8


def test_the_thresholds_fire_again_only_after_the_mean_recovers_past_the_hysteresis():
    monitor = BatteryMonitor(RULES)
    assert "pause" in _feed(monitor, [11.1] * 6)
    assert set(_feed(monitor, [11.25] * 6, t0=10)) == {None}, "11.25 V is under pause + 0.1 V: still paused"
    assert _feed(monitor, [12.4] * 6, t0=20) == ["ok"] + [None] * 5, "a fresh pack"
    assert "pause" in _feed(monitor, [11.0] * 6, t0=30), "a second flat battery pauses again"


def test_pause_must_lie_below_warn():
    with pytest.raises(ValueError, match="below the warning"):
        BatteryRules(warn_voltage=11.0, pause_voltage=11.2)


def test_the_virtual_pack_drains_with_time_and_faster_with_motor_effort():
    idle, driving = Pack(BatteryModel(drain=100)), Pack(BatteryModel(drain=100))
    full = idle.voltage()
    assert full == pytest.approx(3 * 4.20 - 0.5 * 0.1)  # a full 3S Li-Po at rest, 0.5 A idle sag
    for _ in range(300):  # 10 s at 30 Hz
        idle.step(1 / 30, 0.0, 0.0, 0.16)
        driving.step(1 / 30, 0.15, 0.75, 0.16)
    assert driving.charge < idle.charge < 1.0
    assert driving.voltage() < idle.voltage() < full
    assert driving.current > idle.current  # and the sag under load with it
    stopped = Pack(BatteryModel(drain=0))
    stopped.step(100.0, 0.22, 0.0, 0.16)
    assert stopped.charge == 1.0


def test_a_paused_session_opens_no_trial_until_resumed(store):
    session = store.create_session(SessionCreate(name="s", world="stage1", algorithm="dqn", robot_namespace="tb3_1"),
                                   Plan(goals=[Point(x=1.0, y=0.0)], trials_per_goal=2))
    other = store.create_session(SessionCreate(name="o", world="stage1", algorithm="dqn", robot_namespace="tb3_2"),
                                 Plan(goals=[Point(x=1.0, y=0.0)], trials_per_goal=1))
    assert store.pause_sessions(["tb3_1"], EMERGENCY_STOP, "alice", {"reason": "test"}) == [session.id]
    assert store.pause_sessions(["tb3_1"], EMERGENCY_STOP, "bob") == [], "paused once"
    paused = store.get_session(session.id).paused
    assert (paused.reason, paused.by) == ("emergency_stop", "alice")
    assert store.get_session(other.id).paused is None, "another robot's session goes on"
    with pytest.raises(Conflict, match=r"paused after an emergency stop \(by alice\).*resume"):
        store.create_trial(session.id, Slot(goal_index=0, repetition=0), Pose(x=0, y=0))
    assert store.resume_session(session.id, "carol", "arena clear").paused is None
    with pytest.raises(Conflict, match="not paused"):
        store.resume_session(session.id, "carol")
    trial = store.create_trial(session.id, Slot(goal_index=0, repetition=0), Pose(x=0, y=0), battery_start=11.9)
    done = store.finish_trial(trial.id, "success", battery_end=11.7)
    assert (done.battery_start, done.battery_end) == (11.9, 11.7)
    kinds = [e.kind for e in store.events(session_id=session.id)]
    assert kinds.count("session_paused") == 1 and kinds.count("session_resumed") == 1
