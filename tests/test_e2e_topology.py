"""The docker-compose topology without Docker: a Zenoh router (`arena router`) and every other part a client
of it (`--connect`), each a separate process on loopback. Two virtual robots in one arena, one camera and one
tracker for both markers, an agent per robot and one evaluation service running a session on each robot at
the same time; then the router dies (kill -9) mid-trial and comes back on the same port."""

from __future__ import annotations

import math
import time

import numpy as np
import yaml
from e2e_helpers import finished_trials, start_next_trial
from helpers import free_port, shipped_model, wait_until

from arena.pipeline import Pipeline, RobotSpec
from domain.world import WORLDS_DIR

WORLD = "stage1"
ROBOTS = (RobotSpec("tb3_1", 0, (0.0, 0.0, 0.0)), RobotSpec("tb3_2", 1, (1.0, 0.0, 0.0)))
# Each robot works its own half of the arena, so the markers never overlap in the camera.
GOALS = {"tb3_1": [(-1.0, 1.0), (-1.0, -1.0)], "tb3_2": [(1.0, 1.0), (1.0, -1.0)]}
VALID = ("success", "collision", "timeout")
RECONNECT_WITHIN = 5.0  # s: the requirement for poses to reach the service again after a router restart


def _session_worlds(directory) -> dict[str, str]:
    """The world each robot's session names. The runner resets a virtual robot to its session world's
    spawn, so tb3_2's session names a copy of stage1 whose spawn is tb3_2's own."""
    directory.mkdir()
    data = yaml.safe_load((WORLDS_DIR / f"{WORLD}.yaml").read_text())
    worlds = {}
    for r in ROBOTS:
        if r.spawn == (data["spawn"]["x"], data["spawn"]["y"], data["spawn"]["yaw"]):
            worlds[r.namespace] = WORLD
            continue
        name = f"{WORLD}_{r.namespace}"
        x, y, yaw = r.spawn
        world = {**data, "name": name, "spawn": {"x": x, "y": y, "yaw": yaw}}
        (directory / f"{name}.yaml").write_text(yaml.safe_dump(world))
        worlds[r.namespace] = name
    return worlds


def _pose_stamps(pipe: Pipeline) -> dict[str, float]:
    """The stamp of each robot's latest decisive pose the service received."""
    robots = pipe.api.get("/api/live/state")["robots"]
    return {r.namespace: robots[r.namespace]["pose"]["t"] for r in ROBOTS}


def _assert_own_trajectory(pipe: Pipeline, trial: dict, own: RobotSpec, other: RobotSpec) -> None:
    """The tracker's trajectory of the trial starts at this robot's spawn and follows this robot's odometry."""
    tracked = pipe.api.get(f"/api/trials/{trial['id']}/trajectory?source=tracker")
    odom = pipe.api.get(f"/api/trials/{trial['id']}/trajectory?source=odom")
    assert len(tracked) > 10 and len(odom) > 10, f"trial {trial['id']}: too few samples"
    x0, y0 = tracked[0]["x"], tracked[0]["y"]
    assert math.dist((x0, y0), own.spawn[:2]) < 0.15, f"{own.namespace} trial starts at ({x0:.2f}, {y0:.2f})"
    assert math.dist((x0, y0), other.spawn[:2]) > 0.5
    t = np.array([s["t"] for s in odom])
    ox, oy = (np.array([s[k] for s in odom]) for k in ("x", "y"))
    inside = [s for s in tracked if t[0] <= s["t"] <= t[-1]]
    off = [math.dist((s["x"], s["y"]), (np.interp(s["t"], t, ox), np.interp(s["t"], t, oy))) for s in inside]
    assert max(off) < 0.15, f"{own.namespace} trial {trial['id']}: tracked pose {max(off):.2f} m from its own odometry"


def test_router_topology_two_robots_one_tracker_survives_a_router_restart(zenoh_ports, tmp_path):
    """Proves: with a router and every part its client, one tracker and one service serve two robots at
    once and each trial's trajectory is its own robot's; after kill -9 of the router mid-trial and a restart
    on the same port every part reconnects, poses reach the service within 5 s and both sessions finish."""
    model = shipped_model("ddqn_stage1")
    worlds = _session_worlds(tmp_path / "worlds")
    # Speed 1: the camera and each robot run their own simulated clock, and those agree only at speed 1.
    with Pipeline(tmp_path / "data", port=free_port()) as pipe:
        router_port = free_port()
        pipe.start_router(router_port)
        pipe.start_service(pose="tracker", extra=["--worlds-dir", str(tmp_path / "worlds")])
        pipe.start_fleet(WORLD, ROBOTS)
        for r in ROBOTS:
            pipe.start_agent(model, pose="tracker", namespace=r.namespace)
        sessions = {r.namespace: pipe.api.post("/api/sessions", {
            "name": f"topology {r.namespace}", "world": worlds[r.namespace], "algorithm": "ddqn",
            "model_id": model, "robot_namespace": r.namespace, "trials_per_goal": 1,
            "goals": [{"x": x, "y": y} for x, y in GOALS[r.namespace]]})["id"] for r in ROBOTS}
        cut = {ns: start_next_trial(pipe, sid)["id"] for ns, sid in sessions.items()}
        time.sleep(1.0)  # both robots on their way

        pipe.group.kill(pipe.live.pop("router"))
        for trial_id in cut.values():
            wait_until(lambda trial_id=trial_id: pipe.api.get(f"/api/trials/{trial_id}")["outcome"], 10,
                       f"trial {trial_id} to be ended", period=0.2, check=pipe.check_alive)
        time.sleep(1.0)
        before = _pose_stamps(pipe)
        pipe.start_router(router_port)
        restarted = time.monotonic()
        wait_until(lambda: all(_pose_stamps(pipe).get(ns, 0) > t for ns, t in before.items()), 30,
                   "fresh poses of both robots", period=0.05, check=pipe.check_alive)
        reconnect = time.monotonic() - restarted
        assert reconnect <= RECONNECT_WITHIN, f"poses reached the service {reconnect:.1f} s after the router restart"

        for sid in sessions.values():
            start_next_trial(pipe, sid)  # the interrupted slot again; the service then runs the rest of the plan
        successes = 0
        for own, other in (ROBOTS, ROBOTS[::-1]):
            trials = wait_until(lambda own=own: finished_trials(pipe, sessions[own.namespace]), 240,
                                f"the session of {own.namespace} to finish", period=0.5, check=pipe.check_alive)
            first = cut[own.namespace]
            assert {t["id"]: t["outcome"] for t in trials if t["outcome"] not in VALID} == {first: "interrupted"}
            counted = [t for t in trials if t["outcome"] in VALID]
            assert sorted(t["goal_index"] for t in counted) == [0, 1] and all(t["id"] > first for t in counted)
            for trial in counted:
                _assert_own_trajectory(pipe, trial, own, other)
            successes += sum(t["outcome"] == "success" for t in counted)
        assert successes >= 3, f"only {successes} of 4 trials succeeded"
        pipe.check_alive()
