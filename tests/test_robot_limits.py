"""The robot's own limits: the virtual robot (a real ``arena sim robot`` process, even ``--ideal``) holds any
Twist to the Burger's 0.22 m/s and 2.84 rad/s and stops, until reset, when it leaves the arena's bounds; the
live agent publishes only commands within those limits and refuses a goal outside its bounds, saying why in
its status. All over real Zenoh sessions on loopback."""

from __future__ import annotations

import json
import math
import queue
import time

import numpy as np
import pytest
import torch
from helpers import wait_until

from agent.live import LivePolicy
from agent.live_node import AgentNode
from agent.model_file import action_spec, load_model, observation_spec, save_model
from agent.networks import PAPER_NETWORK, build_q_network
from arena.processes import ProcessGroup, arena_argv
from domain import robot as limits
from domain.task import TaskConfig
from sim import kinematics
from wire import codecs, keys
from wire.session import open_session
from wire.subscriber import decode_json, subscribe

SPEED = 4.0
NS = "tb3_1"
# stage1 without its +x wall: the one way out of the arena
OPEN_WORLD = """name: open_east
bounds: {xmin: -1.85, xmax: 1.85, ymin: -1.85, ymax: 1.85}
spawn: {x: 1.2, y: 0.0, yaw: 0.0}
walls:
  - {center: [-1.925, 0.0], size: [0.15, 3.85]}
  - {center: [0.0, 1.925], size: [3.85, 0.15]}
  - {center: [0.0, -1.925], size: [3.85, 0.15]}
cylinders: []
training_goals: {xmin: -1.65, xmax: 1.65, ymin: -1.65, ymax: 1.65, clearance: 0.3}
evaluation_goals: [[-1.5, 1.5]]
markers:
  dictionary: DICT_APRILTAG_36h11
  size: 0.15
  items: []
"""


def _robot(group: ProcessGroup, world: str, *extra: str):
    child = group.start("robot", arena_argv("sim", "robot", "--world", world, "--namespace", NS, "--speed", str(SPEED),
                                            "--ideal", *extra))
    group.wait_for_line(child, "ready", timeout=30)
    return child


def _drive(session, v: float, w: float, sim_seconds: float) -> None:
    pub = session.declare_publisher(keys.cmd_vel(NS))
    end = time.monotonic() + sim_seconds / SPEED
    while time.monotonic() < end:
        pub.put(codecs.encode_twist(v, w))
        time.sleep(0.02)


def _feed(session):
    truth: queue.Queue = queue.Queue()
    events: queue.Queue = queue.Queue()
    subscribe(session, keys.sim_truth(NS), codecs.decode_odom, lambda _k, m: truth.put(m))
    subscribe(session, keys.sim_event(NS), decode_json, lambda _k, m: events.put(m))
    truth.get(timeout=10)  # connected to the robot
    return truth, events


def _drain(q: queue.Queue) -> list:
    out = []
    while not q.empty():
        out.append(q.get_nowait())
    return out


def test_clamp_twist_holds_commands_to_the_burgers_limits():
    assert (limits.MAX_LINEAR, limits.MAX_ANGULAR) == (0.22, 2.84)
    assert kinematics.Realism.realistic().max_linear == limits.MAX_LINEAR  # the simulated firmware clamps the same
    assert limits.clamp_twist(-1e300, 1e300) == (-limits.MAX_LINEAR, limits.MAX_ANGULAR)
    assert limits.clamp_twist(0.1, float("nan")) == limits.clamp_twist(float("inf"), 0.5) == (0.0, 0.0)
    assert limits.clamp_twist(0.15, -1.5) == (0.15, -1.5)


@pytest.mark.parametrize("huge", [1e3, 1e300])
def test_a_huge_twist_drives_the_robot_at_its_limits(zenoh_ports, huge):
    """It drove an ``--ideal`` robot to x = -2.7e60: no clamp, and a tick's jump skipped every wall."""
    with ProcessGroup() as group:
        _robot(group, "stage1")
        session = open_session()
        try:
            truth, _ = _feed(session)
            _drive(session, -huge, huge, 2.0)
            moving = [m for m in _drain(truth) if m.v or m.w]
            assert moving, "the robot never moved"
            assert max(abs(m.v) for m in moving) == pytest.approx(limits.MAX_LINEAR)
            assert max(abs(m.w) for m in moving) == pytest.approx(limits.MAX_ANGULAR)
            last = moving[-1]
            assert math.hypot(last.x, last.y) < limits.MAX_LINEAR * 2.5, (last.x, last.y)  # 2 s at 0.22 m/s at most
        finally:
            session.close()


def test_leaving_the_arena_stops_the_robot_until_reset(zenoh_ports, tmp_path):
    world = tmp_path / "open_east.yaml"
    world.write_text(OPEN_WORLD)
    with ProcessGroup() as group:
        _robot(group, str(world))
        session = open_session()
        try:
            truth, events = _feed(session)
            _drive(session, 0.22, 0.0, 4.0)  # 0.88 m east from x = 1.2: the bounds end at 1.85
            out = [e for e in _drain(events) if e["type"] == "out_of_bounds"]
            assert len(out) == 1, _drain(events)
            x_stop, y_stop, _ = out[0]["pose"]
            assert 1.8 < x_stop <= 1.85 and out[0]["left_at"][0] > 1.85
            _drive(session, 0.22, 0.0, 1.0)  # commands change nothing now
            last = _drain(truth)[-1]
            assert (last.x, last.v, last.w) == (pytest.approx(x_stop), 0.0, 0.0)
            replies = list(session.get(keys.sim_reset(NS), payload=json.dumps({}), timeout=5.0))
            assert json.loads(replies[0].ok.payload.to_bytes())["ok"]
            _drive(session, 0.0, 1.0, 1.0)
            assert _drain(truth)[-1].w == pytest.approx(1.0), "after a reset it moves again"
        finally:
            session.close()


def _model(path, task: TaskConfig, action: int):
    """A model that always picks ``action`` of ``task``."""
    net = build_q_network(PAPER_NETWORK)
    with torch.no_grad():
        net[-1].weight.zero_()
        net[-1].bias.copy_(torch.nn.functional.one_hot(torch.tensor(action), task.n_actions).float())
    save_model(path, net, {"algorithm": "ddqn", "world": "stage1", "observation": observation_spec(),
                           "actions": action_spec(task), "network": PAPER_NETWORK.to_dict(), "task": "paper",
                           "training": {"command": "hand-built", "seed": 0}, "arena_version": "0.1.0"})
    return load_model(path)


@pytest.fixture
def agent(zenoh_ports, tmp_path):
    """An agent on odometry whose model always asks 0.5 m/s and 4 rad/s, beyond the Burger's limits, and a
    session that talks to it."""
    task = TaskConfig.paper().replace(linear_speed=0.5, actions=(-4.0, -2.0, 0.0, 2.0, 4.0))
    policy = LivePolicy(_model(tmp_path / "fast.pt", task, 4), task, use_tracker=False)
    node_session, session = open_session(), open_session()
    node = AgentNode(node_session, policy, NS, pose_source="odom")
    yield node, session
    node.stop()
    session.close()
    node_session.close()


def test_the_agent_publishes_only_commands_within_the_robots_limits(agent):
    node, session = agent
    cmds: queue.Queue = queue.Queue()
    subscribe(session, keys.cmd_vel(NS), codecs.decode_twist, lambda _k, t: cmds.put(t))
    time.sleep(0.5)
    session.put(keys.goal_pose(NS), codecs.encode_pose_stamped(1.5, 0.0, 0.0, 0.0))
    session.put(keys.odom(NS), codecs.encode_odom(0.0, 0.0, 0.0, 0.0, 0.0, 0.0))
    wait_until(lambda: node.policy.goal and node.policy.pose, 10, "goal and pose")
    session.put(keys.scan(NS), codecs.encode_scan(np.full(360, 2.0, np.float32), 0.0))
    wait_until(lambda: node.last.state == "driving", 10, "the agent to drive")
    assert (node.last.linear, node.last.angular) == (0.5, 4.0)  # what the model asks
    v, w = wait_until(lambda: next((c for c in _drain(cmds) if c != (0.0, 0.0)), None), 10, "a driving command")
    assert (v, w) == pytest.approx((limits.MAX_LINEAR, limits.MAX_ANGULAR))


def test_the_agent_refuses_a_goal_outside_its_bounds_and_says_why(agent):
    """A goal at (1e308, 1e308) was taken: the agent drove in circles with no trial running."""
    node, session = agent
    statuses: queue.Queue = queue.Queue()
    subscribe(session, keys.agent_status(NS), decode_json, lambda _k, s: statuses.put(s))
    time.sleep(0.5)
    session.put(keys.goal_pose(NS), codecs.encode_pose_stamped(1e308, 1e308, 0.0, 0.0))
    wait_until(lambda: node.policy.rejected_goals == 1, 10, "the goal refused")
    node.tick()  # the watchdog publishes the status
    status = wait_until(lambda: next((s for s in _drain(statuses) if s["rejected_goals"]), None), 10, "a status")
    assert status["goal"] is None and status["reason"] == "no goal"
    assert "outside the bounds" in status["goal_refusal"] and "1e+308" in status["goal_refusal"]
    session.put(keys.goal_pose(NS), codecs.encode_pose_stamped(1.5, -1.5, 0.0, 0.0))
    wait_until(lambda: node.policy.goal == (1.5, -1.5), 10, "a goal inside the bounds taken")
