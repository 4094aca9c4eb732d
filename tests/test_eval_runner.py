"""The trial runner over real Zenoh on loopback, against scripted robots + agents, with a real SQLite store."""

from __future__ import annotations

import math
import time

import pytest
from eval_scripted_robot import ScriptedRobot

from domain.robot import FOOTPRINT_RADIUS
from domain.world import load_world, parse_world
from evaluation.outcomes import TrialRules, judge_scan
from evaluation.pose_trust import TrustRules
from evaluation.runner import Runner
from evaluation.runner_config import RunnerConfig
from evaluation.runner_protocol import RunnerError
from evaluation.schemas import Plan, Point, SessionCreate, SessionOut, TrialOut
from evaluation.store import Store
from wire.codecs import decode_scan
from wire.session import open_session

FAST_ROBOTS = TrustRules(max_speed=2.5)  # the scripted robots drive up to 2 m/s of robot time, no Burger could
GOAL = (-1.5, 1.5)  # stage1's first evaluation goal, 2.12 m from the spawn (0, 0)


FLOOR = """# stage1's floor with no walls: the arena is only marked on the floor, as a taped area is
name: floor
bounds: {xmin: -1.85, xmax: 1.85, ymin: -1.85, ymax: 1.85}
spawn: {x: 0.0, y: 0.0, yaw: 0.0}
training_goals: {xmin: -1.65, xmax: 1.65, ymin: -1.65, ymax: 1.65, clearance: 0.3}
evaluation_goals: [[-1.5, 1.5], [-1.5, -1.5], [1.5, -1.5], [1.5, 1.5]]
"""


@pytest.fixture
def make_runner(store, zenoh_ports, tmp_path):
    runners: list[Runner] = []
    worlds = tmp_path / "worlds"
    worlds.mkdir()
    (worlds / "floor.yaml").write_text(FLOOR)

    def make(**config) -> Runner:
        config.setdefault("trust", FAST_ROBOTS)
        runners.append(Runner(store, open_session(), RunnerConfig(**config), worlds_dir=worlds))
        return runners[-1]

    yield make
    for runner in runners:
        runner.close()


@pytest.fixture
def robots():
    made: list[ScriptedRobot] = []

    def make(ns: str, behaviour: str = "drive", **kw) -> ScriptedRobot:
        made.append(ScriptedRobot(ns, behaviour, **kw))
        return made[-1]

    yield make
    for robot in made:
        robot.close()


def new_session(store: Store, ns: str, goals=(GOAL,), trials_per_goal: int = 1, world: str = "stage1") -> SessionOut:
    spec = SessionCreate(name=f"test {ns}", world=world, algorithm="ddqn", robot_namespace=ns)
    return store.create_session(spec, Plan(goals=[Point(x=x, y=y) for x, y in goals], trials_per_goal=trials_per_goal))


def retry(action, timeout: float = 15.0):
    """Run ``action`` until the runner stops refusing (the Zenoh mesh and the robot's first poses take a moment)."""
    deadline = time.monotonic() + timeout
    while True:
        try:
            return action()
        except RunnerError:
            if time.monotonic() > deadline:
                raise
            time.sleep(0.05)


def start(runner: Runner, session: SessionOut) -> TrialOut:
    return retry(lambda: runner.start_trial(session, session.next_slot, "tester"))


def finished(store: Store, trial_id: int, timeout: float = 20.0) -> TrialOut:
    deadline = time.monotonic() + timeout
    while (trial := store.get_trial(trial_id)).outcome is None:
        assert time.monotonic() < deadline, f"trial {trial_id} did not end"
        time.sleep(0.05)
    return trial


def reason_of(store: Store, trial_id: int) -> str:
    return next(e for e in store.events(trial_id=trial_id) if e.kind == "trial_finished").detail["reason"]


def test_success_is_decided_on_the_goal_radius_and_everything_is_recorded(store, make_runner, robots):
    runner = make_runner(sim=True)
    robot = robots("tb3_1", "drive", velocity=1.0)
    session = new_session(store, "tb3_1")
    trial = finished(store, start(runner, session).id)

    assert trial.outcome == trial.auto_outcome == "success" and reason_of(store, trial.id) == "goal_reached"
    # time is measured on the robot's stamps (5x faster than the wall clock): 2.12 m at 1 m/s, minus the radius
    assert 1.8 <= trial.episode_time <= 2.1
    assert trial.path_length == pytest.approx(math.hypot(*GOAL) - 0.25, abs=0.15)
    assert robot.stops >= 1, "the agent must be told to stop at the end"
    [reset] = robot.resets
    assert abs(reset["x"]) <= 0.05 and abs(reset["y"]) <= 0.05 and abs(reset["yaw"]) <= 0.1
    assert trial.start.x == pytest.approx(reset["x"], abs=0.02)

    samples = store.trajectory(trial.id)
    for source in ("tracker", "odom"):
        stamps = [s.t for s in samples if s.source == source]
        sent = [t for t in robot.published[source] if stamps[0] <= t <= stamps[-1]]
        assert stamps == sorted(sent), f"every {source} pose of the trial is stored, once"
    assert math.hypot(samples[-1].x - GOAL[0], samples[-1].y - GOAL[1]) < 0.25
    topics = [m.topic for m in store.messages(trial.id)]
    assert topics.count("goal_pose") == 1 and topics.count("scan") >= 5
    assert topics.count("cmd_vel") == trial.n_commands > 10


def test_two_robots_collide_at_once_by_scan_and_by_leaving_the_arena(store, make_runner, robots):
    """tb3_2 leaves an arena with no walls (in stage1 the walls' footprint rule would end it first)."""
    runner = make_runner(sim=True)
    robots("tb3_1", "crash", after=5)
    robots("tb3_2", "away", velocity=2.0)
    a, b = new_session(store, "tb3_1"), new_session(store, "tb3_2", world="floor")
    trial_a, trial_b = start(runner, a), start(runner, b)
    trial_a, trial_b = finished(store, trial_a.id), finished(store, trial_b.id)
    assert (trial_a.outcome, reason_of(store, trial_a.id)) == ("collision", "scan_range")
    assert (trial_b.outcome, reason_of(store, trial_b.id)) == ("collision", "out_of_bounds")
    assert store.trajectory(trial_b.id, "tracker")[-1].x > 1.85


def trial_scans(store: Store, trial_id: int):
    return [decode_scan(m.data) for m in store.messages(trial_id) if m.topic == "scan"]


def finish_event(store: Store, trial_id: int) -> dict:
    return next(e for e in store.events(trial_id=trial_id) if e.kind == "trial_finished").detail


def test_driving_into_a_wall_seen_by_an_lds01_ends_as_a_footprint_collision(store, make_runner, robots):
    """The LDS-01 driver publishes 0.0 for every range under 0.12 m, so no scan ever shows the wall up
    close; the tracked pose and the world file do."""
    stage1 = load_world("stage1")  # inner face of the east wall at x = 1.85
    runner = make_runner(sim=True)
    robots("tb3_1", "wall", velocity=0.5, real_world=stage1)  # heads east (yaw 0 +- 0.1 rad of jitter)
    trial = finished(store, start(runner, new_session(store, "tb3_1")).id)

    assert (trial.outcome, reason_of(store, trial.id)) == ("collision", "footprint")
    last = store.trajectory(trial.id, "tracker")[-1]
    assert last.x > 1.7 and FOOTPRINT_RADIUS <= stage1.clearance(last.x, last.y) < FOOTPRINT_RADIUS + 0.01
    assert finish_event(store, trial.id)["clearance"] == pytest.approx(stage1.clearance(last.x, last.y))
    scans = trial_scans(store, trial.id)
    assert len(scans) >= 5 and all(s.range_min == pytest.approx(0.12) for s in scans)
    assert scans[-1].ranges[180] == 0.0, "LDS-01 scans: 0.0 where nothing returned (the west wall is 3.5+ m away)"
    assert not any(judge_scan(TrialRules(), s.ranges, s.range_min, s.range_max) for s in scans)


def test_pushing_against_an_obstacle_missing_from_the_world_file_ends_as_a_stall(store, make_runner, robots):
    """A box on the real floor that the world file lacks: the footprint rule cannot see it and the LDS-01
    reads 0.0 toward it, but the robot is commanded forward and does not move."""
    data = load_world("stage1").model_dump(mode="json", exclude={"source"})
    data["walls"].append({"center": [1.1, 0.0], "size": [0.2, 1.2], "yaw_deg": 0})
    real = parse_world(data)
    runner = make_runner(sim=True)
    robot = robots("tb3_1", "wall", velocity=0.5, real_world=real)
    trial = finished(store, start(runner, new_session(store, "tb3_1")).id)

    assert (trial.outcome, reason_of(store, trial.id)) == ("collision", "stall")
    assert robot.touched_at is not None
    samples = store.trajectory(trial.id, "tracker")
    assert samples[-1].x == pytest.approx(1.0 - FOOTPRINT_RADIUS, abs=0.01)
    ended = samples[0].t + trial.episode_time
    assert 0.99 <= ended - robot.touched_at <= 1.3, "judged about a second of robot time after it stopped"
    assert finish_event(store, trial.id)["stalled_for"] >= 1.0
    last = trial_scans(store, trial.id)[-1]
    assert last.ranges[0] == 0.0, "the box 0.105 m ahead is under the LDS-01's minimum: 0.0"
    assert judge_scan(TrialRules(), last.ranges, last.range_min, last.range_max) is None


def test_timeout_counts_robot_time_not_wall_time(store, make_runner, robots):
    runner = make_runner(sim=True, rules=TrialRules(timeout=3.0))
    robot = robots("tb3_1", "stay")
    trial = finished(store, start(runner, new_session(store, "tb3_1")).id)
    assert trial.outcome == "timeout" and 3.0 <= trial.episode_time < 3.2
    assert robot.stops >= 1


@pytest.mark.parametrize("behaviour, reason", [("vanish", "agent_gone"), ("lose", "tracking_lost"),
                                               ("mute", "no_pose")])
def test_losing_the_agent_or_the_robot_interrupts_the_trial_and_stops_the_robot(store, make_runner, robots,
                                                                                  behaviour, reason):
    runner = make_runner(sim=True)
    robot = robots("tb3_1", behaviour, after=5)
    trial = finished(store, start(runner, new_session(store, "tb3_1")).id)
    assert trial.outcome == "interrupted" and reason_of(store, trial.id) == reason
    assert [e.kind for e in store.events(trial_id=trial.id)][-2:] == ["trial_interrupted", "trial_finished"]
    assert robot.stops >= 1


def test_operator_abort_stops_the_robot_and_is_logged(store, make_runner, robots):
    runner = make_runner(sim=True)
    robot = robots("tb3_1", "stay")
    trial = start(runner, new_session(store, "tb3_1"))
    runner.abort_trial(trial, "alice", "cable in the way")
    trial = store.get_trial(trial.id)  # the abort returns once the trial is closed
    assert trial.outcome == "aborted" and robot.stops >= 1
    event = store.events(trial_id=trial.id)[-1]
    assert (event.kind, event.actor, event.detail["note"]) == ("trial_finished", "alice", "cable in the way")


def test_real_arena_trials_wait_for_the_operator_to_confirm_the_start(store, make_runner, robots):
    runner = make_runner(sim=False)
    robots("far", "drive", start=(1.0, 1.0, 0.0))
    robots("tb3_1", "drive", velocity=1.0)
    far, session = new_session(store, "far"), new_session(store, "tb3_1", trials_per_goal=2)

    deadline = time.monotonic() + 15
    while "pose" not in runner.hub.state({"far"})["robots"].get("far", {}):  # until the runner has seen it
        assert time.monotonic() < deadline, "the runner never saw robot 'far'"
        time.sleep(0.05)
    with pytest.raises(RunnerError, match="m from the start"):
        runner.confirm_at_start(far, "alice")
    with pytest.raises(RunnerError, match="confirm"):
        runner.start_trial(session, session.next_slot, "alice")
    retry(lambda: runner.confirm_at_start(session, "alice"))
    first = finished(store, runner.start_trial(session, session.next_slot, "alice").id)
    assert first.outcome == "success"
    session = store.get_session(session.id)
    with pytest.raises(RunnerError, match="confirm"):  # each trial needs its own confirmation
        runner.start_trial(session, session.next_slot, "alice")


def test_simulated_session_runs_its_whole_plan_unattended(store, make_runner, robots):
    runner = make_runner(sim=True, seed=7)
    robot = robots("tb3_1", "drive", velocity=2.0)
    session = new_session(store, "tb3_1", goals=(GOAL, (1.5, 1.5)), trials_per_goal=2)
    start(runner, session)
    deadline = time.monotonic() + 30
    while (session := store.get_session(session.id)).trials_done < session.trials_planned:
        assert time.monotonic() < deadline, f"only {session.trials_done} of {session.trials_planned} trials ran"
        time.sleep(0.1)
    trials = store.list_trials(session_id=session.id)
    assert [(t.goal_index, t.repetition, t.outcome) for t in trials] == [
        (0, 0, "success"), (1, 0, "success"), (0, 1, "success"), (1, 1, "success")]
    assert len(robot.resets) == 4 and len({(r["x"], r["y"], r["yaw"]) for r in robot.resets}) == 4
    assert sum(e.kind == "robot_reset" for e in store.events(session_id=session.id)) == 4


def test_a_hiccup_of_the_pose_pauses_the_trial_which_then_ends_by_the_rules(store, make_runner, robots):
    """No pose for 1 s of wall clock (5 s of robot time) mid-trial: the trial pauses instead of being
    interrupted, its clock stopped, and ends with success; the pause is logged and reported beside the time."""
    runner = make_runner(sim=True)
    robots("tb3_1", "hiccup", velocity=0.5, after=20, hiccup=50)  # 50 steps of 0.02 s wall, 0.1 s robot time
    trial = finished(store, start(runner, new_session(store, "tb3_1")).id)
    assert trial.outcome == "success" and reason_of(store, trial.id) == "goal_reached"
    [pause] = [e.detail for e in store.events(trial_id=trial.id) if e.kind == "trial_paused"]
    assert pause["why"] == "no_pose" and 0.9 <= pause["wall"] < 3.0, pause  # 1 s, longer when the machine is loaded
    assert pause["paused"] == pytest.approx(5.0, abs=1.0), "on the robot's clock, 5x the wall clock's"
    assert trial.paused_time == pytest.approx(pause["paused"], abs=1e-3)
    assert 3.4 <= trial.episode_time <= 4.3, "1.87 m at 0.5 m/s, the pause left out"
