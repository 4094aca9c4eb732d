"""The live SSE stream over a real uvicorn server on loopback, read with httpx: state on connect, thinning,
robot filter, a trial followed live from a scripted robot, and a reconnect with Last-Event-ID that replays
exactly the part of the trail the client missed."""

from __future__ import annotations

import socket
import threading
import time

import httpx
import pytest
import uvicorn
from eval_scripted_robot import ScriptedRobot
from httpx_sse import connect_sse

from evaluation.app import app_factory
from evaluation.runner import Runner
from evaluation.runner_config import RunnerConfig
from evaluation.schemas import Plan, Point, SessionCreate
from evaluation.settings import Settings
from wire.session import open_session


@pytest.fixture
def service(store, token, tmp_path, zenoh_ports):
    """The service app with a real runner, under uvicorn on a free loopback port."""
    runner = Runner(store, open_session(), RunnerConfig(sim=True, live_rate=15.0))
    app = app_factory(Settings(data_dir=tmp_path, token=token, static_dir=None), runner=runner, store=store)
    sock = socket.socket()
    sock.bind(("127.0.0.1", 0))
    server = uvicorn.Server(uvicorn.Config(app, log_level="warning"))
    thread = threading.Thread(target=server.run, kwargs={"sockets": [sock]}, daemon=True)
    thread.start()
    while not server.started:
        time.sleep(0.02)
    url = f"http://127.0.0.1:{sock.getsockname()[1]}"
    with httpx.Client(base_url=url, headers={"Authorization": f"Bearer {token}"}, timeout=10) as client:
        yield client, runner, store
    server.should_exit = True
    thread.join(15)
    sock.close()


def read(client: httpx.Client, until, path: str = "/api/live/stream", headers=None, timeout: float = 15.0):
    """Events of one connection, as (type, data, id), up to and including the first for which ``until`` holds."""
    got = []
    deadline = time.monotonic() + timeout
    with connect_sse(client, "GET", path, headers=headers or {}) as source:
        for sse in source.iter_sse():
            if not sse.data:  # a keep-alive ping
                continue
            got.append((sse.event, sse.json(), sse.id))
            if until(got[-1]):
                return got
            assert time.monotonic() < deadline, f"stream never satisfied the condition; got {got[-5:]}"
    raise AssertionError("the stream ended")


def feed_trail(hub, ns: str, trial_id: int, stamps) -> list[list[float]]:
    points = []
    for t in stamps:
        x, y = 0.01 * t, -0.02 * t
        hub.pose(ns, "tracker", float(t), x, y, 0.5, {"trial_id": trial_id, "elapsed": float(t), "goal_distance": 1.0})
        points.append([float(t), round(x, 4), round(y, 4), 0.5])
    return points


def test_reconnect_with_last_event_id_replays_exactly_the_missed_trail(service):
    client, runner, _ = service
    hub = runner.hub
    hub.trial("tb3_1", {"trial_id": 7, "state": "running", "goal": [1.0, 1.0]})
    first = feed_trail(hub, "tb3_1", 7, range(0, 10))

    events = read(client, lambda e: e[0] == "pose")
    kinds = [e[0] for e in events]
    assert kinds[:2] == ["trial", "trail"], "state first: the trial, then its trail"
    trail = events[1][1]
    assert trail == {"ns": "tb3_1", "trial_id": 7, "points": first, "complete": True}
    last_id = events[-1][2]

    missed = feed_trail(hub, "tb3_1", 7, range(10, 25))
    events = read(client, lambda e: e[0] == "pose", headers={"Last-Event-ID": last_id})
    [trail] = [d for kind, d, _ in events if kind == "trail"]
    assert trail["complete"] is False and trail["points"] == missed

    events = read(client, lambda e: e[0] == "pose", headers={"Last-Event-ID": "another-run-5"})
    [trail] = [d for kind, d, _ in events if kind == "trail"]
    assert trail["complete"] is True and trail["points"] == first + missed


def test_stream_thins_bursts_and_filters_robots(service):
    client, runner, _ = service
    hub = runner.hub
    feed_trail(hub, "tb3_2", 3, range(0, 1))
    events = read(client, lambda e: e[0] == "pose", path="/api/live/stream?robot=tb3_2")
    last_id = events[-1][2]
    for t in range(1, 301):  # 300 poses at once: a browser gets the latest, not a backlog
        hub.pose("tb3_1", "tracker", float(t), 0.0, 0.0, 0.0)
        hub.pose("tb3_2", "tracker", float(t), 0.0, 0.0, 0.0)
    events = read(client, lambda e: e[0] == "pose" and e[1]["t"] == 300.0, path="/api/live/stream?robot=tb3_2",
                  headers={"Last-Event-ID": last_id})
    poses = [d for kind, d, _ in events if kind == "pose"]
    assert {d["ns"] for _, d, _ in events} == {"tb3_2"}
    assert len(poses) < 10 and poses[-1]["t"] == 300.0

    assert client.get("/api/live/stream", params={"robot": "bad name"}).status_code == 422
    assert "/api/live/stream" in client.get("/openapi.json").json()["paths"]
    state = client.get("/api/live/state").json()
    assert state["robots"]["tb3_1"]["pose"]["t"] == 300.0


def test_a_trial_is_followed_live_from_start_to_success(service):
    client, runner, store = service
    robot = ScriptedRobot("tb3_1", "drive", velocity=0.2)  # a Burger's pace: faster poses are refused as forged
    try:
        spec = SessionCreate(name="live", world="stage1", algorithm="ddqn", robot_namespace="tb3_1")
        session = store.create_session(spec, Plan(goals=[Point(x=1.2, y=0.0)], trials_per_goal=1))
        seen = set()

        def agent_and_pose(event) -> bool:  # the runner has heard the agent's token and the robot's poses
            seen.add(event[0] if event[0] != "agent" or event[1]["alive"] else "agent down")
            return {"agent", "pose"} <= seen

        read(client, agent_and_pose)
        deadline = time.monotonic() + 15
        while (answer := client.post(f"/api/sessions/{session.id}/trials")).status_code == 409:
            assert time.monotonic() < deadline, answer.text
            time.sleep(0.1)
        assert answer.status_code == 201, answer.text
        trial_id = answer.json()["id"]
        events = read(client, lambda e: e[0] == "trial" and e[1]["trial_id"] == trial_id and e[1]["state"] == "finished")
        final = events[-1][1]
        assert final["outcome"] == "success" and final["goal"] == [1.2, 0.0] and final["elapsed"] > 0.5
        live = [d["goal_distance"] for kind, d, _ in events if kind == "pose" and d["trial_id"] == trial_id]
        assert len(live) >= 2 and live[-1] < live[0], "live poses carry the trial and show the robot approaching"
    finally:
        robot.close()
