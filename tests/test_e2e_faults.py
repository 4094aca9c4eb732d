"""Fault tests of the whole system, each part a real process over Zenoh (embedded peers on loopback):
what happens to the robot and to the trial when a part dies, and whether the session goes on after."""

from __future__ import annotations

import time

import pytest
from e2e_helpers import command_inbox, first_stop_after
from helpers import free_port, shipped_model, wait_until

from arena.pipeline import Pipeline
from wire.session import open_session

NS = "tb3_1"


@pytest.fixture
def pipe(zenoh_ports, tmp_path):
    with Pipeline(tmp_path / "data", port=free_port()) as p:
        yield p


def _start_trial(pipe: Pipeline, world: str = "stage1") -> dict:
    session = pipe.api.post("/api/sessions", {"name": "faults", "world": world, "algorithm": "ddqn",
                                              "robot_namespace": NS, "trials_per_goal": 1})
    pipe.api.post(f"/api/sessions/{session['id']}/trials")
    return session


def _running_trial(pipe: Pipeline, session_id: int, timeout: float = 30.0) -> dict:
    """The session's running trial. No check_alive: these tests kill parts on purpose."""
    def running() -> dict | None:
        return next((t for t in pipe.api.get(f"/api/sessions/{session_id}/trials") if t["outcome"] is None), None)

    return wait_until(running, timeout, "a trial to start", period=0.1)


def _outcome(pipe: Pipeline, trial_id: int, timeout: float = 10.0) -> dict:
    def ended() -> dict | None:
        trial = pipe.api.get(f"/api/trials/{trial_id}")
        return trial if trial["outcome"] is not None else None

    return wait_until(ended, timeout, f"trial {trial_id} to be ended", period=0.1)


def test_tracker_killed_the_robot_is_stopped_within_half_a_second_and_the_trial_is_marked(pipe):
    """Proves: losing the pose source mid-trial stops the robot at once and the trial is not continued."""
    model = shipped_model("ddqn_stage1")
    pipe.start_service(pose="tracker")
    pipe.start_scene("stage1")
    pipe.start_agent(model, pose="tracker")
    watcher = open_session()
    try:
        inbox = command_inbox(watcher, NS)
        session = _start_trial(pipe)
        trial = _running_trial(pipe, session["id"])
        time.sleep(1.5)  # driving
        killed = time.monotonic()
        pipe.group.kill(pipe.live.pop("tracker"))
        assert first_stop_after(inbox, killed) <= 0.5
        ended = _outcome(pipe, trial["id"])
        assert ended["outcome"] == "interrupted"
        reasons = [e["detail"] for e in pipe.api.get(f"/api/trials/{trial['id']}/events") if e["kind"] == "trial_interrupted"]
        assert reasons and "track" in str(reasons[0]).lower()
    finally:
        watcher.close()


def test_agent_killed_the_robot_stops_by_its_own_timeout_and_the_trial_is_marked(pipe):
    """Proves: with no agent left to command it, the virtual robot stops itself (0.5 s command timeout,
    like the real robot's) and the service marks the running trial instead of waiting for its timeout."""
    model = shipped_model("ddqn_stage1")
    pipe.start_service(pose="odom")
    robot = pipe._start("robot", "sim", "robot", "--world", "stage1", "--namespace", NS, ready="ready")
    pipe.start_agent(model, pose="odom")
    pipe_session = _start_trial(pipe)
    trial = _running_trial(pipe, pipe_session["id"])
    time.sleep(1.5)
    seen = len(robot.lines)
    killed = time.monotonic()
    pipe.group.kill(pipe.live.pop("agent"))
    wait_until(lambda: any("no command for 0.5 s: stopping" in line for line in robot.lines[seen:]), 3,
               "the robot to stop itself", period=0.02)
    assert time.monotonic() - killed < 1.5
    assert _outcome(pipe, trial["id"])["outcome"] == "interrupted"


def test_service_killed_mid_session_restart_loses_no_finished_trial(pipe):
    """Proves: kill -9 of the evaluation service keeps every finished trial, marks the running one
    interrupted, and the session carries on after a restart."""
    model = shipped_model("ddqn_stage1")
    pipe.start_service(pose="odom")
    pipe._start("robot", "sim", "robot", "--world", "stage1", "--namespace", NS, "--speed", "2", ready="ready")
    pipe.start_agent(model, pose="odom")
    session = _start_trial(pipe)
    first = _running_trial(pipe, session["id"])
    finished = _outcome(pipe, first["id"], timeout=90)
    second = _running_trial(pipe, session["id"])
    assert second["id"] != first["id"]
    pipe.group.kill(pipe.live.pop("serve"))
    pipe.start_service(pose="odom")
    after = {t["id"]: t for t in pipe.api.get(f"/api/sessions/{session['id']}/trials")}
    assert after[first["id"]]["outcome"] == finished["outcome"]
    assert after[first["id"]]["episode_time"] == finished["episode_time"]
    assert after[second["id"]]["outcome"] == "interrupted"
    pipe.api.post(f"/api/sessions/{session['id']}/trials")
    third = _running_trial(pipe, session["id"])
    assert third["id"] not in after
    assert _outcome(pipe, third["id"], timeout=90)["outcome"] in ("success", "collision", "timeout")
