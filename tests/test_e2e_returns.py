"""Sessions that run themselves without a teleport, and trials that survive a hiccup, on the real processes
(virtual robot, tracker, agent, evaluation service over embedded Zenoh on loopback)."""

from __future__ import annotations

import math
import os
import signal
import threading
import time

import pytest
from e2e_helpers import command_inbox, finished_trials, first_stop_after, start_next_trial
from helpers import free_port, shipped_model, wait_until

from arena.pipeline import Pipeline
from domain.world import load_world
from evaluation.return_drive import start_offset
from wire import codecs, keys
from wire.session import open_session
from wire.subscriber import decode_json, subscribe

NS = "tb3_1"
# 1.27 m from the spawn: a CI-sized session
NEAR_GOALS = [{"x": x, "y": y} for x, y in ((0.9, 0.9), (-0.9, 0.9), (-0.9, -0.9), (0.9, -0.9))]


@pytest.fixture
def pipe(zenoh_ports, tmp_path):
    with Pipeline(tmp_path / "data", port=free_port()) as p:
        yield p


class Truth:
    """The simulator's ground truth as each trial starts, and its contact events while no trial runs."""

    def __init__(self, session, world) -> None:
        self.world, self.lock = world, threading.Lock()
        self.latest, self.running = None, False
        self.starts: list[tuple[float, float]] = []  # m, rad from the spawn
        self.contacts: list[dict] = []
        self.subs = [subscribe(session, keys.sim_truth(NS), codecs.decode_odom, self._truth),
                     subscribe(session, keys.trial_events(), decode_json, self._trial),
                     subscribe(session, keys.sim_event(NS), decode_json, self._sim)]

    def _truth(self, _k, odom) -> None:
        with self.lock:
            self.latest = odom

    def _trial(self, _k, event: dict) -> None:
        with self.lock:
            self.running = event.get("type") == "trial_started"
            if self.running:
                self.starts.append(start_offset(self.latest.x, self.latest.y, self.latest.yaw, self.world))

    def _sim(self, _k, event: dict) -> None:
        with self.lock:
            if event.get("type") == "collision" and not self.running:
                self.contacts.append(event)


@pytest.mark.parametrize("controller", ["path", "policy"])
def test_without_teleport_the_robot_drives_back_and_the_session_runs_to_the_end_unattended(pipe, controller):
    """Proves: `arena serve --sim --no-teleport` never resets the robot; after each trial it drives back
    (either controller) and the next trial starts, checked against the simulator's truth, with no operator
    action."""
    pipe.start_service(pose="odom", extra=["--no-teleport", "--return-controller", controller])
    pipe._start("robot", "sim", "robot", "--world", "stage1", "--namespace", NS, "--speed", "3",
                "--odom-scale-error", "0", "--odom-slip", "0", ready="ready")  # odom = truth: the tracker's job
    pipe.start_agent(shipped_model("ddqn_stage1"), pose="odom")
    watcher = open_session()
    try:
        truth = Truth(watcher, load_world("stage1"))
        wait_until(lambda: truth.latest, 20, "the simulator's truth", period=0.1, check=pipe.check_alive)
        session = pipe.api.post("/api/sessions", {"name": "returns", "world": "stage1", "algorithm": "ddqn",
                                                  "robot_namespace": NS, "goals": NEAR_GOALS, "trials_per_goal": 1})
        start_next_trial(pipe, session["id"])
        trials = wait_until(lambda: finished_trials(pipe, session["id"]), 120, "the session to run its plan",
                            period=0.5, check=pipe.check_alive)

        def returned() -> list | None:
            events = pipe.api.get(f"/api/sessions/{session['id']}/events")
            done = [e for e in events if e["kind"] in ("robot_returned", "return_stopped")]
            return events if len(done) == 4 else None  # after each trial, the last one too

        events = wait_until(returned, 60, "the drive back after the last trial", period=0.5, check=pipe.check_alive)
    finally:
        watcher.close()
    kinds = [e["kind"] for e in events]
    assert "robot_reset" not in kinds and "autorun_stopped" not in kinds and "return_stopped" not in kinds
    assert [t["outcome"] for t in trials] == ["success"] * 4
    assert kinds.count("robot_returned") == 4 and not truth.contacts
    assert len(truth.starts) == 4
    for off, turn in truth.starts:  # the runner's tolerances, on the simulator's ground truth
        assert off <= 0.10 and turn <= math.radians(15)
    for detail in (e["detail"] for e in events if e["kind"] == "robot_returned"):
        assert detail["controller"] == controller and detail["waypoints"] == 1  # straight back: an empty arena
        assert 3.0 < detail["time"] < 40.0
    asked = pipe.api.post(f"/api/sessions/{session['id']}/return", {"operator": "tester"})  # already there: at once
    assert asked["kind"] == "return_requested"


def test_a_stalled_tracker_pauses_the_trial_which_then_ends_normally(pipe):
    """Proves: the tracker SIGSTOPped for 1.5 s mid-trial makes the robot hold within 0.5 s; the trial
    pauses instead of being interrupted, resumes with fresh poses, ends by the rules and keeps its pause."""
    pipe.start_service(pose="tracker")
    pipe.start_scene("stage1")
    pipe.start_agent(shipped_model("ddqn_stage1"), pose="tracker")
    tracker = pipe.live["tracker"]
    watcher = open_session()
    try:
        inbox = command_inbox(watcher, NS)
        session = pipe.api.post("/api/sessions", {"name": "hiccup", "world": "stage1", "algorithm": "ddqn",
                                                  "robot_namespace": NS, "trials_per_goal": 1})
        trial = start_next_trial(pipe, session["id"])
        time.sleep(3.0)  # driving towards the goal 2.1 m away
        stopped = time.monotonic()
        os.kill(tracker.proc.pid, signal.SIGSTOP)
        try:
            held = first_stop_after(inbox, stopped)
            time.sleep(max(0.0, 1.5 - (time.monotonic() - stopped)))
        finally:
            os.kill(tracker.proc.pid, signal.SIGCONT)

        def ended() -> dict | None:
            t = pipe.api.get(f"/api/trials/{trial['id']}")
            return t if t["outcome"] else None

        ended = wait_until(ended, 60, "the trial to end", period=0.2, check=pipe.check_alive)
    finally:
        watcher.close()
    assert held <= 0.5, f"the robot was told to hold {held:.2f} s after the tracker stalled"
    assert ended["outcome"] == "success", ended
    pauses = [e["detail"] for e in pipe.api.get(f"/api/trials/{trial['id']}/events") if e["kind"] == "trial_paused"]
    assert len(pauses) == 1 and pauses[0]["why"] in ("no_pose", "tracking_lost")
    assert 1.0 <= pauses[0]["paused"] <= 2.5 and 0.8 <= pauses[0]["wall"] <= 2.5
    assert ended["paused_time"] == pytest.approx(pauses[0]["paused"], abs=1e-3)
    assert 8.0 < ended["episode_time"] < 30.0, "the episode time leaves the pause out"
