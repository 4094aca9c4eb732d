"""Forged poses: any process on the mesh may publish a robot's tracked_pose or odom. One forged message must
not decide a trial: a pose no Burger could reach is refused (and logged in the trial's event log), and a
success needs the other pose source to agree, across frames that differ as a real robot's odometry does."""

from __future__ import annotations

import math
import time

import pytest
from eval_scripted_robot import ScriptedRobot
from helpers import wait_until

from domain.world import load_world
from evaluation.outcomes import GOAL_REACHED, TIMED_OUT, TrialRules
from evaluation.pose_trust import Accepted, TrustRules
from evaluation.runner import Runner
from evaluation.runner_config import RunnerConfig
from evaluation.runner_protocol import RunnerError
from evaluation.schemas import Plan, Point, Pose, SessionCreate, TrialOut
from evaluation.store import now
from evaluation.trial_watch import TrialWatch
from wire import codecs, keys
from wire.session import open_session

GOAL = (-1.5, 1.5)
TRUST = TrustRules()


@pytest.mark.parametrize("forged", [GOAL, (3.0, 0.0)], ids=["success", "collision"])
def test_one_forged_pose_decides_nothing_and_is_logged(store, zenoh_ports, forged):
    """A robot standing at the start; another process publishes one tracked pose at the goal (a forged
    success) or outside the arena (a forged collision). The trial times out, as the robot did nothing."""
    runner = Runner(store, open_session(), RunnerConfig(sim=True, rules=TrialRules(timeout=3.0)))
    robot = ScriptedRobot("tb3_1", "stay")
    forger = open_session()
    try:
        session = store.create_session(SessionCreate(name="forged", world="stage1", algorithm="ddqn",
                                                     robot_namespace="tb3_1"),
                                       Plan(goals=[Point(x=GOAL[0], y=GOAL[1])], trials_per_goal=1))
        trial = wait_until(lambda: _try_start(runner, session), 15.0, "the trial to start")
        time.sleep(0.2)
        forger.put(keys.tracked_pose("tb3_1"), codecs.encode_pose_stamped(*forged, 0.0, robot.t + 0.01))
        trial = wait_until(lambda: (t := store.get_trial(trial.id)).outcome and t, 20.0, "the trial to end")
    finally:
        forger.close()
        robot.close()
        runner.close()
    assert trial.outcome == "timeout", f"one forged pose at {forged} decided a {trial.outcome}"
    events = store.events(trial_id=trial.id)
    [refused] = [e for e in events if e.kind == "pose_refused"]
    assert refused.detail["source"] == "tracker" and (refused.detail["x"], refused.detail["y"]) == forged
    assert "jump" in refused.detail["why"]
    assert events[-1].detail["refused_poses"] == 1
    assert all(math.hypot(s.x, s.y) < 0.1 for s in store.trajectory(trial.id)), "the forged pose is not stored"


def _try_start(runner: Runner, session):
    try:
        return runner.start_trial(session, session.next_slot, "tester")
    except RunnerError:
        return None


def _watch(decisive: str = "tracker", references: dict[str, Accepted] | None = None) -> TrialWatch:
    trial = TrialOut(id=1, session_id=1, world="stage1", algorithm="ddqn", goal_index=0,
                     goal=Point(x=GOAL[0], y=GOAL[1]), repetition=0, start=Pose(x=0, y=0), started_at=now(),
                     ended_at=None, outcome=None, auto_outcome=None, override_reason=None, episode_time=None,
                     path_length=None, min_clearance=None, n_commands=None, shortest_path=None)
    refs = references or {decisive: Accepted(0.0, 0.0, 0.0, 0.0, 0.0)}
    return TrialWatch(trial, "tb3_1", load_world("stage1"), TrialRules(), 0.0, (0.0, 0.0), True, trust=TRUST,
                      decisive=decisive, references=refs)


def _drive(watch: TrialWatch, odom, *, speed: float = 0.2, hz: float = 30.0):
    """The tracker (decisive) follows the straight line from (0, 0) to the goal at ``speed`` and stays there; ``odom(x, y,
    s)`` says where odometry puts the robot after ``s`` metres (None: no odometry). Returns the ending and
    the metres driven when it came."""
    heading, distance = math.atan2(GOAL[1], GOAL[0]), math.hypot(*GOAL)
    for i in range(1, int((distance / speed + 2.0) * hz)):  # on to the goal and 2 s standing there
        t = i / hz
        s = min(speed * t, distance)
        x, y = s * math.cos(heading), s * math.sin(heading)
        if odom is not None:
            ox, oy, oyaw = odom(x, y, s)
            assert watch.refuse("odom", ox, oy, oyaw, t, t) is None
        assert watch.refuse("tracker", x, y, heading, t, t) is None
        ending = watch.on_pose(x, y, t, t)
        if ending is not None:
            return ending, s
    return None, None


def test_a_success_needs_odometry_in_another_frame_with_drift_to_agree():
    """A real robot's odometry starts where it was switched on, turned against the world, and drifts with
    distance (here 5 % scale error): it still vouches for the tracker's arrival."""
    origin, turn = (2.0, -1.0), 0.7  # the world start (0, 0, yaw 0) is odom (2, -1, yaw 0.7)
    watch = _watch(references={"tracker": Accepted(0.0, 0.0, 0.0, 0.0, 0.0),
                               "odom": Accepted(*origin, turn, 0.0, 0.0)})

    def odom(x, y, _s):
        x, y = 1.05 * x, 1.05 * y
        return (origin[0] + x * math.cos(turn) - y * math.sin(turn),
                origin[1] + x * math.sin(turn) + y * math.cos(turn), turn)

    ending, s = _drive(watch, odom)
    assert ending == GOAL_REACHED and s == pytest.approx(math.hypot(*GOAL) - 0.25, abs=0.01)
    assert watch.trust_events() == ([], {})


def test_a_success_the_odometry_does_not_see_is_not_decided():
    """The tracker's poses walk to the goal at a Burger's speed (a forger that moves carefully), while the
    robot's odometry says it stands at the start: no success, and the log says why."""
    watch = _watch(references={"tracker": Accepted(0.0, 0.0, 0.0, 0.0, 0.0), "odom": Accepted(0.0, 0.0, 0.0, 0.0, 0.0)})
    ending, _ = _drive(watch, lambda x, y, s: (0.0, 0.0, 0.0))
    assert ending is None
    events, counts = watch.trust_events()
    assert events[0][0] == "arrival_unconfirmed" and "other source puts the robot" in events[0][1]["why"]
    assert counts["unconfirmed_arrivals"] > 0


def test_without_a_second_source_the_decisive_one_decides():
    ending, _ = _drive(_watch(), None)
    assert ending == GOAL_REACHED


def test_a_burger_at_full_speed_is_believed_and_a_jump_is_not():
    watch = _watch()
    for i in range(1, 31):  # 0.22 m/s at 30 Hz with 1 cm of tracker noise
        noise = 0.01 * (-1) ** i
        assert watch.refuse("tracker", 0.22 * i / 30 + noise, noise, 0.0, i / 30, i / 30) is None
    why = watch.refuse("tracker", 0.5, 0.0, 0.0, 31 / 30, 31 / 30)
    assert why is not None and "jump of 0.27 m" in why
    assert watch.refuse("tracker", 0.23, 0.0, 0.0, 32 / 30, 32 / 30) is None, "the robot is followed on"


def test_a_forged_stamp_can_neither_buy_a_jump_nor_time_the_trial_out():
    watch = _watch()
    why = watch.refuse("tracker", 0.0, 0.0, 0.0, 1000.0, 1.0)  # 1000 s of robot time after 1 s of wall time
    assert why is not None and "ahead of the wall clock" in why
    assert watch.refuse("tracker", 0.0, 0.0, 0.0, 20.0, 1.0) is None, "20x the wall clock (simulation) is fine"
    assert watch.refuse("tracker", 0.0, 0.0, 0.0, 100.0, 4.0) is not None, "the 100 s timeout, 4 s in: refused"
    assert watch.refuse("tracker", 0.0, 0.0, 0.0, 100.0, 5.0) is None
    assert watch.on_pose(0.0, 0.0, 100.0, 5.0) == TIMED_OUT
