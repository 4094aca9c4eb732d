"""The trial-ending rules as pure functions: success, collision (footprint on the world's geometry, stall,
scan, out of bounds), timeout, and the one-trial bookkeeping built on them."""

from __future__ import annotations

import math

import numpy as np
import pytest

from domain.robot import FOOTPRINT_RADIUS, TRACKER_MARGIN
from domain.world import Bounds, load_world
from evaluation.outcomes import (
    FOOTPRINT_COLLISION,
    GOAL_REACHED,
    OUT_OF_BOUNDS,
    SCAN_COLLISION,
    STALL,
    TIMED_OUT,
    StallWatch,
    TrialRules,
    judge_footprint,
    judge_pose,
    judge_scan,
    nearest_return,
)
from evaluation.schemas import Point, Pose, TrialOut
from evaluation.store import now
from evaluation.trial_watch import TrialWatch
from sim import kinematics
from sim.lidar import LidarModel, scan

RULES = TrialRules()
BOUNDS = Bounds(xmin=-1.85, xmax=1.85, ymin=-1.85, ymax=1.85)
GOAL = (1.0, 0.0)


LDS01 = (0.12, 3.5)  # range_min, range_max the LDS-01 driver publishes


def test_defaults_are_the_papers():
    assert (RULES.goal_radius, RULES.collision_range, RULES.timeout) == (0.25, 0.12, 100.0)


def test_one_footprint_for_the_service_and_the_simulator():
    assert FOOTPRINT_RADIUS == 0.105 and kinematics.ROBOT_RADIUS is FOOTPRINT_RADIUS
    assert (RULES.footprint_radius, RULES.footprint_margin) == (FOOTPRINT_RADIUS, TRACKER_MARGIN) == (0.105, 0.01)
    assert (RULES.stall_speed, RULES.stall_time, RULES.stall_distance, RULES.command_hold) == (0.05, 1.0, 0.03, 0.5)


@pytest.mark.parametrize("clearance, expected", [
    (0.2, None), (0.1151, None),        # just outside the margin
    (0.115, None),                      # at the margin: 0.105 + 0.01 is not < it
    (0.1149, FOOTPRINT_COLLISION),      # just inside the margin
    (0.105, FOOTPRINT_COLLISION),       # touching
    (0.0, FOOTPRINT_COLLISION), (-0.05, FOOTPRINT_COLLISION)])  # centre on / inside the obstacle
def test_footprint_touching_the_world_is_a_collision_with_the_trackers_margin(clearance, expected):
    assert judge_footprint(RULES, clearance) == expected


def test_footprint_margin_is_a_setting():
    assert judge_footprint(TrialRules(footprint_margin=0.0), 0.11) is None
    assert judge_footprint(TrialRules(footprint_margin=0.0), 0.1049) == FOOTPRINT_COLLISION
    assert judge_footprint(TrialRules(footprint_margin=0.03), 0.13) == FOOTPRINT_COLLISION


def test_footprint_is_judged_on_the_world_file_from_the_pose():
    world = load_world("stage1")  # inner face of the east wall at x = 1.85
    watch = TrialWatch(_trial(goal=(1.5, 1.5)), "tb3_1", world, RULES, t0=0.0, start_xy=(0.0, 0.0), sim=True)
    assert watch.on_pose(1.85 - 0.1151, 0.0, t=1.0) is None
    assert watch.on_pose(1.85 - 0.1149, 0.0, t=1.1) == FOOTPRINT_COLLISION
    assert watch.clearance == pytest.approx(0.1149)


def test_footprint_wins_over_an_arrival_at_the_same_pose():
    assert judge_pose(RULES, BOUNDS, (1.7, 0.0), 1.75, 0.0, elapsed=1.0, clearance=0.1) == FOOTPRINT_COLLISION


@pytest.mark.parametrize("x, expected", [(0.7501, GOAL_REACHED), (0.75, None), (1.0, GOAL_REACHED),
                                         (1.2499, GOAL_REACHED), (1.25, None)])
def test_success_is_strictly_inside_the_goal_radius(x, expected):
    assert judge_pose(RULES, BOUNDS, GOAL, x, 0.0, elapsed=1.0) == expected


@pytest.mark.parametrize("x, y, expected", [(1.85, 0.0, None), (1.8501, 0.0, OUT_OF_BOUNDS),
                                            (0.0, -1.86, OUT_OF_BOUNDS), (-1.85, 1.85, None)])
def test_leaving_the_arena_bounds_is_a_collision(x, y, expected):
    assert judge_pose(RULES, BOUNDS, (0.0, 1.0), x, y, elapsed=0.0) == expected


def test_out_of_bounds_wins_over_reaching_a_goal_at_the_edge():
    assert judge_pose(RULES, BOUNDS, (1.8, 0.0), 1.9, 0.0, elapsed=0.0) == OUT_OF_BOUNDS


@pytest.mark.parametrize("elapsed, expected", [(99.999, None), (100.0, TIMED_OUT), (250.0, TIMED_OUT)])
def test_timeout_at_the_configured_time(elapsed, expected):
    assert judge_pose(RULES, BOUNDS, GOAL, 0.0, 0.0, elapsed) == expected


def test_arrival_on_the_last_step_is_a_success_not_a_timeout():
    assert judge_pose(RULES, BOUNDS, GOAL, 0.9, 0.0, elapsed=100.0) == GOAL_REACHED


@pytest.mark.parametrize("nearest, expected", [(0.10, SCAN_COLLISION), (0.1199, SCAN_COLLISION), (0.12, None),
                                              (0.5, None)])
def test_scan_collision_is_a_valid_return_strictly_below_the_collision_range(nearest, expected):
    ranges = np.full(360, 3.5, dtype=np.float32)
    ranges[97] = nearest
    assert judge_scan(RULES, ranges, range_min=0.05, range_max=3.5) == expected  # a scanner that sees 0.05 m


def test_no_return_readings_are_not_obstacles():
    ranges = np.array([0.0, -1.0, np.nan, np.inf, 0.5], dtype=np.float32)
    assert judge_scan(RULES, ranges, 0.0, 3.5) is None and nearest_return(ranges, 0.0, 3.5) == pytest.approx(0.5)
    assert nearest_return(np.zeros(360), *LDS01) == math.inf


def test_readings_outside_the_scans_own_limits_are_not_returns():
    ranges = np.full(360, 2.0, dtype=np.float32)
    ranges[0] = 0.10  # under the LaserScan's range_min: not a return, whatever its value
    ranges[1] = 4.0  # over range_max
    assert judge_scan(RULES, ranges, *LDS01) is None and nearest_return(ranges, *LDS01) == pytest.approx(2.0)
    assert judge_scan(RULES, ranges, 0.05, 3.5) == SCAN_COLLISION


def test_an_lds01_scan_against_a_wall_is_zeros_and_never_a_collision():
    """Touching the east wall of stage1: the LDS-01 driver publishes 0.0 for every beam under 0.12 m."""
    world = load_world("stage1")
    pose = np.array([1.85 - 0.105, 0.0, 0.0])
    ranges = scan(world, pose, None, LidarModel(noise_sigma=0.0, driver="lds01"))
    assert ranges[0] == 0.0 and (ranges == 0.0).sum() > 30, "the beams toward the wall read 0.0"
    assert judge_scan(RULES, ranges, *LDS01) is None
    assert judge_scan(RULES, np.zeros(360, np.float32), *LDS01) is None


@pytest.mark.parametrize("field", ["goal_radius", "collision_range", "timeout", "footprint_radius", "stall_speed",
                                   "stall_time", "stall_distance", "command_hold"])
@pytest.mark.parametrize("bad", [0.0, -1.0, math.nan, math.inf])
def test_rules_refuse_nonsense(field, bad):
    with pytest.raises(ValueError, match=field):
        TrialRules(**{field: bad})


@pytest.mark.parametrize("bad", [-0.01, math.nan, math.inf])
def test_footprint_margin_may_be_zero_but_not_nonsense(bad):
    assert TrialRules(footprint_margin=0.0).footprint_margin == 0.0
    with pytest.raises(ValueError, match="footprint_margin"):
        TrialRules(footprint_margin=bad)


def drive(stall: StallWatch, seconds: float, v: float, speed: float, *, x0: float = 0.0, pose_hz: float = 30.0,
          command_hz: float = 5.0, noise: float = 0.0, seed: int = 0):
    """Command (v, .) at ``command_hz`` while the pose moves along x at ``speed`` (m/s), seen at ``pose_hz``
    with Gaussian noise; the first ending and the stamp it came at."""
    rng = np.random.default_rng(seed)
    next_command = 0.0
    for k in range(int(seconds * pose_hz) + 1):
        t = k / pose_hz
        if t >= next_command - 1e-9:
            stall.on_command(v, t)
            next_command += 1.0 / command_hz
        x, y = x0 + speed * t + rng.normal(0, noise), rng.normal(0, noise)
        ending = stall.on_pose(x, y, t)
        if ending is not None:
            return ending, t
    return None, None


def test_commanding_forward_without_moving_for_a_second_is_a_stall():
    ending, t = drive(StallWatch(RULES), 3.0, v=0.15, speed=0.0, noise=0.002)
    assert ending == STALL and t == pytest.approx(1.0, abs=0.05)


@pytest.mark.parametrize("speed", [0.05, 0.15])
def test_slow_progress_is_not_a_stall(speed):
    assert drive(StallWatch(RULES), 10.0, v=0.15, speed=speed, noise=0.002) == (None, None)


def test_creeping_slower_than_the_stall_distance_per_stall_time_is_a_stall():
    ending, t = drive(StallWatch(RULES), 5.0, v=0.15, speed=0.02)
    assert ending == STALL and t == pytest.approx(1.0, abs=0.05)


@pytest.mark.parametrize("v", [0.0, 0.05, -0.15])
def test_turning_in_place_stopping_or_reversing_is_not_a_stall(v):
    """linear.x 0 with any angular.z is turning in place; 0.05 is at the threshold, not above it."""
    assert drive(StallWatch(RULES), 5.0, v=v, speed=0.0, noise=0.002) == (None, None)


def test_stall_time_is_a_setting():
    ending, t = drive(StallWatch(TrialRules(stall_time=2.5)), 5.0, v=0.15, speed=0.0)
    assert ending == STALL and t == pytest.approx(2.5, abs=0.05)


def test_a_stopped_command_or_a_silent_agent_restarts_the_stall_clock():
    stall = StallWatch(RULES)
    stall.on_command(0.15, 0.0)
    assert stall.on_pose(0.0, 0.0, 0.0) is None
    stall.on_command(0.15, 0.4)
    assert stall.on_pose(0.0, 0.0, 0.8) is None
    assert stall.on_pose(0.0, 0.0, 1.0) is None, "no command for 0.6 s: the motor timeout stopped the robot"
    stall.on_command(0.15, 1.1)  # forward again: a new run starts here
    assert stall.on_pose(0.0, 0.0, 1.1) is None
    stall.on_command(0.15, 1.5)
    stall.on_command(0.0, 1.9)  # the agent held: the run ends
    assert stall.on_pose(0.0, 0.0, 2.2) is None
    for t in (2.5, 2.75, 3.0, 3.25):
        stall.on_command(0.15, t)
        assert stall.on_pose(0.0, 0.0, t) is None
    stall.on_command(0.15, 3.5)
    assert stall.on_pose(0.0, 0.0, 3.5) == STALL and stall.stalled_for(3.5) == 1.0


def test_a_watch_judges_stall_from_the_commands_it_is_given():
    """Commands carry no stamp: the watch stamps each with the latest message time."""
    world = load_world("stage1")
    watch = TrialWatch(_trial(), "tb3_1", world, RULES, t0=10.0, start_xy=(0.0, 0.0), sim=True)
    assert watch.on_pose(0.3, 0.0, 10.0) is None
    for k in range(1, 5):
        watch.on_command(0.15, 1.5)  # stamped 10.0, 10.25, ...
        assert watch.on_pose(0.3, 0.0, 10.0 + 0.25 * k) is None, "the first pose under the command anchors the stall"
    watch.on_command(0.15, 1.5)
    assert watch.on_pose(0.3, 0.0, 11.25) == STALL
    assert watch.end_detail(STALL) == {"goal_distance": pytest.approx(0.7), "clearance": pytest.approx(1.55),
                                       "stalled_for": 1.0}


def _trial(goal=(1.0, 0.0)) -> TrialOut:
    return TrialOut(id=1, session_id=1, world="stage1", algorithm="ddqn", goal_index=0, goal=Point(x=goal[0], y=goal[1]),
                    repetition=0, start=Pose(x=0, y=0), started_at=now(), ended_at=None, outcome=None,
                    auto_outcome=None, override_reason=None, episode_time=None, path_length=None, min_clearance=None,
                    n_commands=None, shortest_path=None)


def test_a_watch_ignores_messages_from_before_its_clock_started_and_measures_the_trial():
    watch = TrialWatch(_trial(), "tb3_1", load_world("stage1"), RULES, t0=50.0, start_xy=(0.0, 0.0), sim=True)
    assert watch.on_scan(np.full(360, 0.05), 49.9, 0.0, 3.5) is None, "a scan from before the goal must not end the trial"
    assert watch.on_pose(0.9, 0.0, t=49.0) is None, "a pose from before the goal must not end the trial"
    assert watch.on_pose(0.5, 0.0, t=52.0) is None
    watch.on_command(0.15, 0.0)
    assert watch.on_pose(0.8, 0.0, t=53.5) == GOAL_REACHED
    m = watch.metrics()
    assert m["episode_time"] == pytest.approx(3.5) and m["path_length"] == pytest.approx(0.8)
    assert m["min_clearance"] == pytest.approx(1.05) and m["n_commands"] == 1  # (0.8, 0): 1.05 m from the east wall
