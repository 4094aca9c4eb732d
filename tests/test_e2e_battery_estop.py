"""Battery and emergency stop with the real processes (virtual robot, live agent, evaluation service over
embedded Zenoh): a draining battery warns and then pauses the session; the emergency stop halts the robot
within 0.5 s even with the agent SIGSTOPped, the woken agent does not drive on, the session stays paused
until resumed; ``arena stop`` through the service, and straight over Zenoh when the service is down."""

from __future__ import annotations

import os
import queue
import signal
import subprocess
import sys
import time

import pytest
from e2e_helpers import first_stop_after, start_next_trial
from helpers import REPO, free_port, shipped_model, wait_until

from arena.pipeline import Pipeline
from evaluation.client import ApiError
from wire import codecs, keys
from wire.session import open_session
from wire.subscriber import subscribe

NS = "tb3_1"
STILL = 1e-3  # m/s and rad/s: the simulator's truth at rest is exactly 0 (no motor noise while stopped)


@pytest.fixture
def pipe(zenoh_ports, tmp_path):
    with Pipeline(tmp_path / "data", port=free_port()) as p:
        yield p


def _robot(pipe: Pipeline, *extra: str):
    return pipe._start("robot", "sim", "robot", "--world", "stage1", "--namespace", NS, *extra, ready="ready")


def _session(pipe: Pipeline, goals=None, trials_per_goal: int = 1) -> dict:
    body = {"name": "battery and e-stop", "world": "stage1", "algorithm": "ddqn", "robot_namespace": NS,
            "trials_per_goal": trials_per_goal}
    if goals:
        body["goals"] = [{"x": x, "y": y} for x, y in goals]
    return pipe.api.post("/api/sessions", body)


def _events(pipe: Pipeline, session_id: int, kind: str) -> list[dict]:
    return [e for e in pipe.api.get(f"/api/sessions/{session_id}/events") if e["kind"] == kind]


def _truth(session) -> queue.Queue:
    """(receive time, v, w) of every ground-truth tick of the virtual robot."""
    inbox: queue.Queue = queue.Queue()
    subscribe(session, keys.sim_truth(NS), codecs.decode_odom, lambda k, o: inbox.put((time.monotonic(), o.v, o.w)))
    return inbox


def _drain(inbox: queue.Queue) -> list:
    out = []
    while not inbox.empty():
        out.append(inbox.get_nowait())
    return out


def test_a_draining_battery_warns_then_pauses_the_session_and_each_trial_keeps_its_voltages(pipe):
    """The virtual pack starts at 62 % (11.61 V at rest) and drains 200 times faster than a real one: driving
    takes it under 11.5 V (warning) and then under 11.2 V (pause) within the first trials."""
    model = shipped_model("ddqn_stage1")
    pipe.start_service(pose="odom", extra=["--trial-timeout", "30"])
    pipe.start_agent(model, pose="odom")
    session = _session(pipe, trials_per_goal=4)
    _robot(pipe, "--battery-drain", "200", "--battery-charge", "0.62")  # last: its battery drains from now on
    start_next_trial(pipe, session["id"])
    warned = wait_until(lambda: [e for e in pipe.api.get("/api/events") if e["kind"] == "battery_warning"], 60,
                        "the battery warning", period=0.2, check=pipe.check_alive)
    assert warned[0]["detail"]["namespace"] == NS and warned[0]["detail"]["voltage"] < 11.5
    paused = wait_until(lambda: pipe.api.get(f"/api/sessions/{session['id']}")["paused"], 60, "the battery pause",
                        period=0.2, check=pipe.check_alive)
    assert paused["reason"] == "battery_low" and paused["by"] == "runner"
    [pause] = _events(pipe, session["id"], "session_paused")
    assert pause["detail"]["voltage"] < 11.2 <= pause["detail"]["pause_voltage"]

    # the trial that was running finishes by the rules; none starts after it
    trials = wait_until(lambda: (ts := pipe.api.get(f"/api/sessions/{session['id']}/trials"))
                        and all(t["outcome"] for t in ts) and ts, 60, "the running trial to finish", period=0.3)
    time.sleep(1.5)
    assert len(pipe.api.get(f"/api/sessions/{session['id']}/trials")) == len(trials), "a paused session went on"
    assert pipe.api.get(f"/api/sessions/{session['id']}")["next_slot"] is not None
    for t in trials:
        assert 9.0 < t["battery_end"] < t["battery_start"] < 11.7, t
    with pytest.raises(ApiError) as refused:
        pipe.api.post(f"/api/sessions/{session['id']}/trials")
    assert refused.value.status_code == 409 and "paused because the robot's battery is low" in str(refused.value)
    with pytest.raises(ApiError) as low:
        pipe.api.post(f"/api/sessions/{session['id']}/resume", {"operator": "tester"})
    assert low.value.status_code == 409 and "swap or charge the battery" in str(low.value)

    live = pipe.api.get("/api/live/state")["robots"][NS]["battery"]
    assert live["level"] == "pause" and live["mean"] < 11.2
    counted = [t for t in trials if t["outcome"] in ("success", "collision", "timeout")]
    points = pipe.api.get("/api/stats/battery", {"session_id": session["id"]})["points"]
    assert sorted(p["trial_id"] for p in points) == sorted(t["id"] for t in counted)


def test_emergency_stop_halts_the_robot_within_half_a_second_with_the_agent_sigstopped(pipe):
    """The agent hangs (SIGSTOP) while driving; the stop request still halts the robot at once (the service's
    own zero Twists), aborts the trial with reason emergency_stop and pauses the session. SIGCONT: the agent
    wakes to a queue of stale scans and its stop, and does not drive. Resume: trials run again."""
    model = shipped_model("ddqn_stage1")
    pipe.start_service(pose="odom")
    _robot(pipe)
    agent = pipe.start_agent(model, pose="odom")
    watcher = open_session()
    stopped_agent = False
    try:
        truth = _truth(watcher)
        commands: queue.Queue = queue.Queue()  # (receive time, v, w) on the robot's cmd_vel
        subscribe(watcher, keys.cmd_vel(NS), codecs.decode_twist, lambda k, c: commands.put((time.monotonic(), *c)))
        session = _session(pipe, goals=[(1.5, 0.0)], trials_per_goal=2)  # straight ahead of the spawn
        trial = start_next_trial(pipe, session["id"])
        wait_until(lambda: any(abs(v) > 0.1 for _, v, _ in _drain(truth)), 10, "the robot to drive", period=0.05)
        time.sleep(0.5)
        os.kill(agent.proc.pid, signal.SIGSTOP)
        stopped_agent = True
        _drain(truth)
        _drain(commands)
        asked = time.monotonic()
        out = pipe.api.post("/api/stop", {"namespace": NS, "operator": "tester", "reason": "test"})
        took = first_stop_after(truth, asked, still=STILL)
        # the agent is stopped: the zero Twists on cmd_vel are the service's own, long before the robot's
        # 0.5 s motor timeout would have stopped it
        zero_at = min(t for t, v, w in _drain(commands) if t >= asked and (v, w) == (0.0, 0.0)) - asked
        print(f"emergency stop: first zero Twist {zero_at:.3f} s, robot at rest {took:.3f} s after the request "
              "(agent SIGSTOPped)")
        assert zero_at <= 0.1
        assert took <= 0.5
        assert out["namespaces"] == [NS] and out["trials_aborted"] == [trial["id"]]
        assert out["sessions_paused"] == [session["id"]]
        ended = pipe.api.get(f"/api/trials/{trial['id']}")
        assert ended["outcome"] == "aborted"
        [finished] = [e for e in pipe.api.get(f"/api/trials/{trial['id']}/events") if e["kind"] == "trial_finished"]
        assert finished["detail"]["reason"] == "emergency_stop" and finished["actor"] == "tester"
        assert pipe.api.get(f"/api/sessions/{session['id']}")["paused"]["reason"] == "emergency_stop"

        time.sleep(2.5)  # past the service's 2 s hold: nothing but the agent could move the robot now
        os.kill(agent.proc.pid, signal.SIGCONT)
        stopped_agent = False
        _drain(truth)
        time.sleep(2.0)
        moving = [(v, w) for _, v, w in _drain(truth) if abs(v) >= STILL or abs(w) >= STILL]
        assert not moving, f"the woken agent drove on: {moving[:5]}"
        status = pipe.api.get("/api/live/state")["robots"][NS]["agent"]["status"]
        assert status["state"] == "holding" and status["reason"] in ("stalled", "no goal"), status

        with pytest.raises(ApiError) as refused:
            pipe.api.post(f"/api/sessions/{session['id']}/trials")
        assert refused.value.status_code == 409 and "paused after an emergency stop" in str(refused.value)
        assert "resume" in str(refused.value)
        resumed = pipe.api.post(f"/api/sessions/{session['id']}/resume", {"operator": "tester", "note": "clear"})
        assert resumed["paused"] is None
        start_next_trial(pipe, session["id"])
        wait_until(lambda: any(abs(v) > 0.1 for _, v, _ in _drain(truth)), 10, "the robot to drive after the resume",
                   period=0.05)
    finally:
        if stopped_agent:
            os.kill(agent.proc.pid, signal.SIGCONT)
        watcher.close()


def _arena_stop(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "arena.cli", "stop", *args], cwd=REPO, capture_output=True, text=True,
                          timeout=60, env=os.environ)


def test_arena_stop_goes_through_the_service_and_straight_to_the_robot_when_the_service_is_down(pipe):
    model = shipped_model("ddqn_stage1")
    pipe.start_service(pose="odom")
    _robot(pipe)
    pipe.start_agent(model, pose="odom")
    session = _session(pipe, goals=[(1.5, 0.0)])
    trial = start_next_trial(pipe, session["id"])
    done = _arena_stop("--namespace", NS, "--url", pipe.api.base, "--data-dir", str(pipe.data_dir), "--reason", "cli")
    assert done.returncode == 0, done.stderr
    assert f"stopped: {NS}" in done.stdout and f"trials aborted: [{trial['id']}]" in done.stdout
    assert pipe.api.get(f"/api/trials/{trial['id']}")["outcome"] == "aborted"

    watcher = open_session()
    try:
        commands: queue.Queue = queue.Queue()
        subscribe(watcher, keys.cmd_vel(NS), codecs.decode_twist, lambda k, t: commands.put(t))
        time.sleep(2.5)  # past the service's own 2 s hold of zero Twists
        _drain(commands)
        down = f"http://127.0.0.1:{free_port()}"
        direct = _arena_stop("--namespace", NS, "--url", down, "--data-dir", str(pipe.data_dir))
        assert direct.returncode == 1, direct.stderr
        assert f"the evaluation service at {down} is unreachable" in direct.stderr
        assert f"published zero velocity directly on {keys.cmd_vel(NS)}" in direct.stdout and "NOT recorded" in direct.stdout
        zeros = [t for t in _drain(commands) if t == (0.0, 0.0)]
        assert len(zeros) >= 20, f"expected the 2 s hold at 20 Hz, got {len(zeros)} zero Twists"
        every = _arena_stop("--url", down, "--data-dir", str(pipe.data_dir))  # no namespace: the robots alive
        assert every.returncode == 1 and f"directly on {keys.cmd_vel(NS)} " in every.stdout, every.stdout
        refused = _arena_stop("--namespace", NS, "--url", down, "--data-dir", str(pipe.data_dir), "--no-direct")
        assert refused.returncode == 2 and "unreachable" in refused.stderr
    finally:
        watcher.close()
