"""Which robots the service follows: only sessions' namespaces, ``--robot`` ones and the default ''. Any
process on the mesh can make up namespaces by the thousand; their messages are dropped before the runner or
the live hub keeps anything for them, and the robots that are followed live in LRU maps of ``max_robots``.
Real Zenoh sessions on loopback, a real runner and store, the scripted robot for a whole trial."""

from __future__ import annotations

import argparse
import json
import time

import pytest
from eval_scripted_robot import ScriptedRobot
from helpers import wait_until

from evaluation.namespaces import LruMap
from evaluation.runner import Runner
from evaluation.runner_config import RunnerConfig
from evaluation.runner_options import add_runner_args, runner_config
from evaluation.schemas import Plan, Point, SessionCreate
from evaluation.store import Store
from wire import codecs, keys
from wire.session import open_session

FAKES = 2000


def _session(store: Store, ns: str):
    return store.create_session(SessionCreate(name=ns, world="stage1", algorithm="ddqn", robot_namespace=ns),
                                Plan(goals=[Point(x=-1.5, y=1.5)], trials_per_goal=1))


@pytest.fixture
def runner(store, zenoh_ports):
    made: list[Runner] = []

    def make(**config) -> Runner:
        made.append(Runner(store, open_session(), RunnerConfig(sim=True, **config)))
        return made[-1]

    yield make
    for r in made:
        r.close()


def _publish_poses(publisher, namespaces, t: float = 1.0) -> None:
    for ns in namespaces:
        publisher.put(keys.tracked_pose(ns), codecs.encode_pose_stamped(0.0, 0.0, 0.0, t))


def test_made_up_namespaces_are_dropped_before_anything_is_kept(store, runner):
    _session(store, "tb3_1")
    r = runner(robots=("tb3_2",))
    publisher = open_session()
    tokens = [publisher.liveliness().declare_token(keys.agent_alive(f"fake_{i}")) for i in range(200)]
    fakes = [f"fake_{i}" for i in range(FAKES)]
    followed = {"", "tb3_1", "tb3_2"}
    try:
        def one_round() -> bool:
            _publish_poses(publisher, fakes + sorted(followed))
            for ns in fakes[:200]:
                publisher.put(keys.agent_status(ns), json.dumps({"state": "ready"}))
            return followed <= set(r._robots)

        wait_until(one_round, 15.0, "the followed robots to be seen", period=0.2)
        one_round()
        assert set(r._robots) == followed
        assert set(r.hub.state()["robots"]) == followed
        assert r.namespaces.dropped >= FAKES
    finally:
        for token in tokens:
            token.undeclare()
        publisher.close()


def test_a_session_created_while_the_service_runs_is_followed(store, runner):
    r = runner()
    robot = ScriptedRobot("tb3_7", "stay")
    try:
        wait_until(lambda: r.namespaces.dropped > 10, 10.0, "the unknown robot's messages to be dropped")
        assert "tb3_7" not in r._robots
        _session(store, "tb3_7")  # as the API creates it: the runner is not told
        wait_until(lambda: (s := r._robots.get("tb3_7")) is not None and s.agent_alive and "tracker" in s.poses, 5.0,
                   "the runner to follow the new session's robot and learn that its agent is alive")
    finally:
        robot.close()


def test_a_trial_starts_at_once_on_the_robot_of_a_session_created_a_moment_ago(store, runner):
    r = runner(session_refresh=60.0)  # no help from the periodic read of the sessions
    robot = ScriptedRobot("tb3_7", "drive", velocity=0.2)  # a Burger's speed: the default trust rules apply
    try:
        wait_until(lambda: r.namespaces.dropped > 10, 10.0, "the unknown robot's messages to be dropped")
        session = _session(store, "tb3_7")
        trial = r.start_trial(session, session.next_slot, "tester")  # no retry: the first request starts it
        trial = wait_until(lambda: (t := store.get_trial(trial.id)).outcome and t, 30.0, "the trial to end")
    finally:
        robot.close()
    assert trial.outcome == "success"


def test_idle_robots_beyond_the_cap_are_forgotten_least_recently_heard_first(runner):
    r = runner(robots=("r1", "r2", "r3", "r4"), max_robots=3)
    publisher = open_session()
    try:
        wait_until(lambda: _publish_poses(publisher, ["r1"]) or "r1" in r._robots, 10.0, "the mesh to connect")
        time.sleep(0.5)  # the repeated r1 poses have all landed
        for ns in ("r2", "r3", "r1", "r4"):  # one pose each, so none arrives late and reorders the map
            _publish_poses(publisher, [ns])
            wait_until(lambda: next(reversed(r._robots)) == ns and ns in r.hub.state()["robots"],  # noqa: B023
                       10.0, f"{ns} to be heard")
        assert list(r._robots) == ["r3", "r1", "r4"]
        assert set(r.hub.state()["robots"]) == {"r3", "r1", "r4"}
    finally:
        publisher.close()


def test_a_busy_entry_is_never_the_one_forgotten():
    forgotten = []
    lru = LruMap(2, evictable=lambda v: v != "busy", on_evict=forgotten.append)
    lru.touch("a", lambda: "busy")
    lru.touch("b", lambda: "idle")
    lru.touch("c", lambda: "idle")
    assert list(lru) == ["a", "c"] and forgotten == ["b"]
    lru.touch("d", lambda: "busy")
    lru.touch("e", lambda: "busy")  # nothing idle is left to forget: the map grows past its limit
    assert list(lru) == ["a", "d", "e"] and forgotten == ["b", "c"]


def test_serve_follows_each_robot_it_is_given():
    parser = argparse.ArgumentParser()
    add_runner_args(parser)
    config = runner_config(parser.parse_args(["--robot", "tb3_1", "--robot", "/tb3_2/"]))
    assert config.robots == ("tb3_1", "tb3_2")
    assert runner_config(parser.parse_args([])).robots == ()
    with pytest.raises(ValueError, match="invalid robot namespace"):
        runner_config(parser.parse_args(["--robot", "tb3 1"]))
