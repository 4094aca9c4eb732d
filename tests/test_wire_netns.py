"""Zenoh across real network links (separate network namespaces): the router on one host, the virtual robot
with its camera on another, the tracker on a third, a commanding client on a fourth. Frames, poses and
commands all cross links; cutting the robot's link stops the robot (its own command timeout, as a real
TurtleBot3's); restoring it lets commands and tracked poses through again."""

from __future__ import annotations

import time

import netns
import pytest
from helpers import PYTHON

from arena.processes import ProcessGroup, arena_argv

REASON = netns.available()
pytestmark = pytest.mark.skipif(REASON is not None, reason=str(REASON))

CLIENT = """
import sys, threading, time
from wire import codecs, keys
from wire.session import ZenohOptions, open_session
from wire.subscriber import subscribe
s = open_session(ZenohOptions(connect=[sys.argv[1]]))
pub = s.declare_publisher(keys.cmd_vel("tb3_1"))
lock = threading.Lock()  # two callback threads print: keep their lines whole
def say(line):
    with lock:
        print(line, flush=True)
subscribe(s, keys.odom("tb3_1"), codecs.decode_odom, lambda k, o: say(f"odom {o.t:.3f} {o.x:.4f} {o.v:.3f}"))
subscribe(s, keys.tracked_pose("tb3_1"), codecs.decode_pose_stamped, lambda k, p: say(f"pose {p.t:.3f} {p.x:.4f}"))
print("client ready", flush=True)
while True:
    pub.put(codecs.encode_twist(0.1, 0.0))
    time.sleep(0.05)
"""


def _odom_lines(child, since: int) -> list[tuple[float, float, float]]:
    return [tuple(map(float, line.split()[1:])) for line in child.lines[since:] if line.startswith("odom ")]


def _pose_xs(child, since: int) -> list[float]:
    return [float(line.split()[2]) for line in child.lines[since:] if line.startswith("pose ")]


def test_robot_stops_when_its_link_is_cut_and_resumes_after(tmp_path):
    script = tmp_path / "client.py"
    script.write_text(CLIENT)
    with netns.Star() as star, ProcessGroup(env={"ARENA_ZENOH_CONNECT_TIMEOUT": "20"}) as group:
        ns_router, ns_robot, ns_tracker, ns_client = star.hub, star.add("robot"), star.add("tracker"), star.add("client")
        camera = tmp_path / "camera.yaml"
        router = group.start("router", star.exec_argv(ns_router, arena_argv("router", "--listen", "tcp/0.0.0.0:7447")))
        group.wait_for_line(router, "listening", timeout=20)
        robot = group.start("robot", star.exec_argv(ns_robot, arena_argv(
            "sim", "robot", "--world", "stage1", "--namespace", "tb3_1", "--spawn=-1.5,0,0", "--camera", "--ideal",
            "--write-camera-info", str(camera), "--connect", f"tcp/{star.hub_address('robot')}:7447")))
        group.wait_for_line(robot, "ready", timeout=30)
        tracker = group.start("tracker", star.exec_argv(ns_tracker, arena_argv(
            "tracker", "run", "--source", "zenoh", "--world", "stage1", "--camera", str(camera), "--robot", "0=tb3_1",
            "--connect", f"tcp/{star.hub_address('tracker')}:7447")))
        group.wait_for_line(tracker, "ready", timeout=30)
        client = group.start("client", star.exec_argv(ns_client, [PYTHON, str(script), f"tcp/{star.hub_address('client')}:7447"]))
        group.wait_for_line(client, "odom", timeout=30)
        group.wait_for_line(client, "pose", timeout=30)  # frames went robot -> tracker, poses tracker -> client
        time.sleep(1.0)
        moving = _odom_lines(client, 0)
        assert moving[-1][2] == pytest.approx(0.1), "commands must reach the robot across the link"
        assert abs(_pose_xs(client, 0)[-1] - moving[-1][1]) < 0.05, "the tracker follows the robot across hosts"

        star.cut("robot")
        group.wait_for_line(robot, "no command for 0.5 s: stopping", timeout=5)
        cut_at = len(client.lines)
        time.sleep(1.0)
        assert not _odom_lines(client, cut_at), "nothing crosses a cut link"

        star.restore("robot")
        deadline = time.monotonic() + 20
        resumed: list = []
        while time.monotonic() < deadline and not any(v == pytest.approx(0.1) for *_, v in resumed):
            time.sleep(0.2)
            resumed = _odom_lines(client, cut_at)
        assert resumed, "the robot did not come back after the link was restored"
        assert any(v == pytest.approx(0.1) for *_, v in resumed), "commands did not get through again"
        group.wait_for_line(client, "pose", timeout=10)
        assert _pose_xs(client, cut_at), "tracked poses flow again once the camera's link is back"
