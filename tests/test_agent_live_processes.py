"""`arena agent run` and `arena sim robot` as separate processes over real Zenoh on loopback."""

from __future__ import annotations

import math
import queue
import threading
import time

import pytest
from helpers import PYTHON, REPO, wait_until

from arena.processes import ProcessGroup, arena_argv
from wire import codecs, keys
from wire.session import open_session
from wire.subscriber import decode_json, subscribe

NS = "tb3_live"
SPEED = 4.0
MODEL = "ddqn_stage1"


class Watch:
    """What the robot and the agent say, collected by real subscribers."""

    def __init__(self, session) -> None:
        self.odom = None
        self.status: dict = {}
        self.cmds: queue.Queue = queue.Queue()
        self._lock = threading.Lock()
        subscribe(session, keys.odom(NS), codecs.decode_odom, self._on_odom)
        subscribe(session, keys.agent_status(NS), decode_json, self._on_status)
        subscribe(session, keys.cmd_vel(NS), codecs.decode_twist, lambda _k, t: self.cmds.put((time.monotonic(), t)))

    def _on_odom(self, _key, odom) -> None:
        self.odom = odom

    def _on_status(self, _key, status) -> None:
        with self._lock:
            self.status = status

    def describe(self) -> str:
        """What was last heard, for a failed wait."""
        return f"agent status {self.status}, odom {self.odom}"


def _send_goal(session, watch: Watch, x: float, y: float) -> None:
    """Publish the goal until the agent's status shows it (the mesh may still be forming)."""
    pub = session.declare_publisher(keys.goal_pose(NS))

    def accepted():
        pub.put(codecs.encode_pose_stamped(x, y, 0.0, time.time(), frame_id="map"))
        time.sleep(0.2)
        return watch.status.get("goal") == [x, y]

    wait_until(accepted, 30, "the agent to accept the goal", detail=watch.describe)


@pytest.fixture
def processes(zenoh_ports):
    with ProcessGroup() as group:
        robot = group.start("robot", arena_argv("sim", "robot", "--world", "stage1", "--namespace", NS,
                                                "--speed", str(SPEED)))
        group.wait_for_line(robot, "ready", timeout=60)
        session = open_session()
        yield group, session
        session.close()


def test_live_agent_drives_the_virtual_robot_to_a_stage1_goal(processes):
    group, session = processes
    agent = group.start("agent", arena_argv("agent", "run", "--model", MODEL, "--namespace", NS, "--pose", "odom",
                                            "--world", "stage1"))
    group.wait_for_line(agent, "ready", timeout=60)
    watch = Watch(session)
    tokens = list(session.liveliness().get(keys.agent_alive(NS), timeout=5.0))
    assert [str(t.ok.key_expr) for t in tokens] == [keys.agent_alive(NS)]
    # --world stage1: a goal beyond its walls (x = 2.5 m, the arena ends at 1.85) is refused
    outside = session.declare_publisher(keys.goal_pose(NS))
    wait_until(lambda: outside.put(codecs.encode_pose_stamped(2.5, 0.0, 0.0, time.time(), frame_id="map"))
               or "outside the bounds" in (watch.status.get("goal_refusal") or ""), 30, "the refusal",
               detail=watch.describe)
    assert watch.status.get("goal") is None
    goal = (-1.0, 1.2)  # behind and to the left of the spawn (0, 0, facing +x): the policy must turn
    _send_goal(session, watch, *goal)
    wait_until(lambda: watch.odom and math.hypot(watch.odom.x - goal[0], watch.odom.y - goal[1]) < 0.25,
               60, "the robot to reach the goal", detail=watch.describe)
    status = wait_until(lambda: watch.status.get("reason") == "goal reached" and watch.status, 10, "the hold",
                        detail=watch.describe)
    assert status["state"] == "holding" and status["algorithm"] == "ddqn" and status["latency_ms"] < 1000
    assert group.stop(agent) == 0 and "stopped" in agent.lines[-1]


def test_robot_is_commanded_to_stop_when_the_pose_source_dies(processes):
    group, session = processes
    relay = group.start("relay", [PYTHON, str(REPO / "tests/procs/agent_pose_relay.py"), NS])
    group.wait_for_line(relay, "ready", timeout=30)
    agent = group.start("agent", arena_argv("agent", "run", "--model", MODEL, "--namespace", NS, "--pose", "tracker"))
    group.wait_for_line(agent, "ready", timeout=60)
    watch = Watch(session)
    _send_goal(session, watch, 1.5, -1.5)
    wait_until(lambda: watch.status.get("state") == "driving", 30, "the agent to drive", detail=watch.describe)
    group.kill(relay)
    killed = time.monotonic()
    wait_until(lambda: watch.status.get("reason") == "pose stale", 10, "the agent to notice the stale pose",
               detail=watch.describe)
    time.sleep(1.0)
    late = []
    while not watch.cmds.empty():
        t, twist = watch.cmds.get_nowait()
        if t > killed + 0.8:  # max age 0.5 s plus one watchdog period and delivery
            late.append(twist)
    assert late and all(twist == (0.0, 0.0) for twist in late), "every command after the pose died must be zero"
    assert watch.odom.v == 0.0 and watch.odom.w == 0.0
    status = watch.status
    assert status["cmd"] == {"linear": 0.0, "angular": 0.0} and status["goal"] == [1.5, -1.5]
