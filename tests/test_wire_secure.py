"""``--secure``: on the secure embedded network only the parts may join, and each sends only what its role
owns; an outside process cannot move the robot, reset it, give it a goal or forge what the service sees."""

from __future__ import annotations

import json
import math
import os
import queue
import stat
import threading
import time

import numpy as np
import pytest
import zenoh
from helpers import REPO, shipped_model, wait_until

from arena.cli import build_parser
from arena.demo import zenoh_flags
from arena.processes import ProcessGroup, arena_argv
from domain.world import load_world
from wire import codecs, keys, secure
from wire.options import zenoh_options
from wire.session import ZenohOptions, open_session, secure_endpoint
from wire.subscriber import subscribe

NS = "tb3_1"


@pytest.fixture
def network(zenoh_ports, tmp_path, monkeypatch):
    """``arena router --secure`` in its own process; yields (process group, credentials folder, a session per role)."""
    monkeypatch.setenv("ARENA_ZENOH_CONNECT_TIMEOUT", "2")  # refusals come quickly
    directory = tmp_path / "zenoh-secure"
    secure_flags = ["--secure", "--secure-dir", str(directory)]
    sessions: list[zenoh.Session] = []

    def join(role: str) -> zenoh.Session:
        sessions.append(open_session(ZenohOptions(secure=str(directory), role=role)))
        return sessions[-1]

    with ProcessGroup() as group:
        router = group.start("router", arena_argv("router", *secure_flags))
        group.wait_for_line(router, "listening on", 30)
        yield group, secure_flags, join
        for s in sessions:
            s.close()


def _reaches(session: zenoh.Session, key: str, payload: bytes, inbox: queue.Queue, tries: int = 10) -> bool:
    """Whether ``payload`` put by ``session`` on ``key`` lands in ``inbox`` (retried: routes take a moment)."""
    pub = session.declare_publisher(key)
    for _ in range(tries):
        pub.put(payload)
        try:
            while True:
                if inbox.get(timeout=0.2) == payload:
                    return True
        except queue.Empty:
            pass
    return False


def _inbox(session: zenoh.Session, key: str) -> queue.Queue:
    inbox: queue.Queue = queue.Queue()
    session.declare_subscriber(key, lambda sample: inbox.put(bytes(sample.payload)))
    time.sleep(0.3)
    return inbox


def test_the_access_control_is_the_deploy_routers():
    """One trust model: the loopback router's rules are those of deploy/zenoh's multi-host routers."""
    def plain(entries):
        return [{k: v for k, v in e.items() if v is not None} for e in entries]

    for name, identity in (("router-acl", "usernames"), ("router-tls", "cert_common_names")):
        acl = json.loads(zenoh.Config.from_file(str(REPO / "deploy" / "zenoh" / f"{name}.json5")).get_json("access_control"))
        assert acl["default_permission"] == "deny" and acl["rules"] == secure.ACCESS_CONTROL["rules"], name
        assert plain(acl["policies"]) == secure.ACCESS_CONTROL["policies"], name
        assert plain(acl["subjects"]) == [{"id": s["id"], identity: s["usernames"]} for s in secure.ACCESS_CONTROL["subjects"]]


@pytest.mark.parametrize(("command", "role"), [
    (["sim", "robot"], "robot"), (["sim", "camera", "--robot", "0=tb3_1"], "robot"),
    (["agent", "run", "--model", "m"], "agent"), (["tracker", "run", "--world", "stage1", "--camera", "c.yaml"], "tracker"),
    (["serve"], "evaluation"), (["stop", "--namespace", "tb3_1"], "evaluation"),
    (["health", "--liveliness", "arena/tb3_1/agent/alive"], "viewer"), (["foxglove"], "viewer")], ids=lambda v: str(v))
def test_each_part_joins_as_its_commands_role(command, role, tmp_path):
    opts = zenoh_options(build_parser().parse_args([*command, "--secure", "--secure-dir", str(tmp_path)]))
    assert (opts.secure, opts.role) == (str(tmp_path), role)


def test_the_demo_hands_secure_on_with_its_data_dir_and_refuses_other_endpoints(tmp_path):
    every_part, service_only = zenoh_flags(build_parser().parse_args(["demo", "--secure", "--data-dir", str(tmp_path)]))
    assert every_part == ["--secure", "--secure-dir", str(tmp_path / "zenoh-secure")] and service_only == []
    with pytest.raises(ValueError, match="--secure"):
        zenoh_options(build_parser().parse_args(["serve", "--secure", "--connect", "tcp/10.0.0.1:7447"]))


def test_the_passwords_are_random_private_and_kept(tmp_path):
    first = secure.credentials(tmp_path / "a")
    path = tmp_path / "a" / secure.CREDENTIALS
    assert stat.S_IMODE(path.stat().st_mode) == 0o600 and stat.S_IMODE(path.parent.stat().st_mode) == 0o700
    assert sorted(first) == sorted(secure.ROLES) and len(set(first.values())) == len(secure.ROLES)
    assert secure.credentials(tmp_path / "a") == first, "a restarted part must find the same passwords"
    assert secure.credentials(tmp_path / "b") != first
    os.chmod(path, 0o644)
    with pytest.raises(ValueError, match="chmod 600"):
        secure.credentials(tmp_path / "a")


def test_an_outsider_cannot_join_nor_forge_what_the_service_sees(network, monkeypatch):
    _group, _flags, join = network
    endpoint = secure_endpoint()
    with pytest.raises(ConnectionError):  # no credentials
        open_session(ZenohOptions(connect=[endpoint]))
    bad = {"user": "agent", "password": "guess"}
    conf = zenoh.Config()
    for key, value in {"mode": "client", "connect/endpoints": [endpoint], "connect/timeout_ms": 2000,
                       "transport/auth/usrpwd": bad}.items():
        conf.insert_json5(key, json.dumps(value))
    with pytest.raises(zenoh.ZError, match="Unable to connect"):
        zenoh.open(conf)
    # A process on the default embedded mesh tries the same ports but never gets in.
    outsider = open_session(ZenohOptions())
    service, robot, tracker, agent = join("evaluation"), join("robot"), join("tracker"), join("agent")
    try:
        scan = codecs.encode_scan(np.full(360, 0.05), 1.0)  # "an obstacle touching the robot": a collision
        odom = codecs.encode_odom(1.5, 1.5, 0.0, 0.0, 0.0, 1.0)  # "at the goal": a success
        for name, encoded in (("scan", scan), ("odom", odom)):
            key = keys.topic(name, NS)
            inbox = _inbox(service, key)
            assert not _reaches(outsider, key, encoded, inbox), f"an outsider's {name} reached the service"
            assert not _reaches(tracker, key, encoded, inbox, tries=5), f"the tracker's forged {name} reached the service"
            assert not _reaches(agent, key, encoded, inbox, tries=5), f"the agent's forged {name} reached the service"
            assert _reaches(robot, key, encoded, inbox), f"the robot's own {name} must reach the service"
        pose = codecs.encode_pose_stamped(1.5, 1.5, 0.0, 1.0)
        inbox = _inbox(service, keys.tracked_pose(NS))
        assert not _reaches(robot, keys.tracked_pose(NS), pose, inbox, tries=5), "only the tracker publishes poses"
        assert _reaches(tracker, keys.tracked_pose(NS), pose, inbox)
        # Liveliness: nobody but the agent can pretend the agent is up.
        seen: queue.Queue = queue.Queue()
        service.liveliness().declare_subscriber(keys.agent_alive(NS), lambda s: seen.put(s.kind), history=True)
        tracker.liveliness().declare_token(keys.agent_alive(NS))
        with pytest.raises(queue.Empty):
            seen.get(timeout=1.0)
        agent.liveliness().declare_token(keys.agent_alive(NS))
        assert seen.get(timeout=3.0) == zenoh.SampleKind.PUT
    finally:
        outsider.close()


class _Truth:
    """The virtual robot's ground-truth pose, as the service's role sees it."""

    def __init__(self, session: zenoh.Session) -> None:
        self.latest: codecs.Odom2D | None = None
        self._lock = threading.Lock()
        subscribe(session, keys.sim_truth(NS), codecs.decode_odom, self._on)

    def _on(self, _key, truth) -> None:
        with self._lock:
            self.latest = truth

    def pose(self) -> tuple[float, float]:
        with self._lock:
            return (self.latest.x, self.latest.y)

    def moved_while(self, session: zenoh.Session, key: str, payload: bytes, seconds: float = 1.5) -> float:
        """How far the robot went while ``session`` kept putting ``payload`` on ``key``."""
        start, pub = self.pose(), session.declare_publisher(key)
        for _ in range(int(seconds / 0.05)):
            pub.put(payload)
            time.sleep(0.05)
        time.sleep(0.3)
        return math.dist(start, self.pose())


def _reset_replies(session: zenoh.Session) -> int:
    return sum(r.ok is not None for r in session.get(keys.sim_reset(NS), payload=json.dumps({}), timeout=2.0))


def test_only_the_agent_drives_and_only_the_service_sets_goals_and_resets(network):
    group, flags, join = network
    shipped_model("ddqn_stage1")
    robot = group.start("robot", arena_argv("sim", "robot", "--world", "stage1", "--namespace", NS, "--ideal", *flags))
    group.wait_for_line(robot, "ready", 90)
    service, viewer, tracker, agent = join("evaluation"), join("viewer"), join("tracker"), join("agent")
    outsider = open_session(ZenohOptions())
    try:
        truth = _Truth(service)
        wait_until(lambda: truth.latest, 15, "the robot's truth to reach the service")
        go = codecs.encode_twist(0.2, 1.0)
        assert truth.moved_while(outsider, keys.cmd_vel(NS), go) < 1e-3, "an outsider moved the robot"
        for intruder in (viewer, tracker):  # the service may: its emergency stop's zero Twists (evaluation/estop.py)
            assert truth.moved_while(intruder, keys.cmd_vel(NS), go) < 1e-3, "another role moved the robot"
        assert truth.moved_while(agent, keys.cmd_vel(NS), go) > 0.05, "the agent's role must drive"
        truth.moved_while(agent, keys.cmd_vel(NS), codecs.encode_twist(0.0, 0.0), seconds=0.5)
        assert _reset_replies(outsider) == 0 and _reset_replies(agent) == 0 and _reset_replies(viewer) == 0
        assert math.dist(truth.pose(), (0.0, 0.0)) > 0.05, "a reset got through"
        assert _reset_replies(service) == 1
        wait_until(lambda: math.dist(truth.pose(), (0.0, 0.0)) < 1e-3, 5, "the service's reset to the spawn")

        driver = group.start("agent", arena_argv("agent", "run", "--model", "ddqn_stage1", "--namespace", NS,
                                                 "--pose", "odom", *flags))
        group.wait_for_line(driver, "ready", 120)
        goal_xy = load_world("stage1").evaluation_goals[0]
        goal = codecs.encode_pose_stamped(*goal_xy, 0.0, 1.0)
        for intruder in (outsider, viewer, tracker, agent):
            assert truth.moved_while(intruder, keys.goal_pose(NS), goal, seconds=1.0) < 1e-3, "a goal got through"
        start = math.dist(truth.pose(), goal_xy)
        service.put(keys.goal_pose(NS), goal)
        wait_until(lambda: math.dist(truth.pose(), goal_xy) < start - 0.2, 30, "the agent to drive to the service's goal")
    finally:
        outsider.close()
