"""The documented access-control example (deploy/zenoh/) really enforces who may command a robot."""

from __future__ import annotations

import json
import queue
import time

import pytest
import zenoh
from helpers import REPO

from wire import codecs, keys
from wire.session import ZenohOptions, open_session
from wire.subscriber import subscribe

DEPLOY = REPO / "deploy" / "zenoh"


@pytest.fixture
def router(zenoh_ports, tmp_path):
    conf = zenoh.Config.from_file(str(DEPLOY / "router-acl.json5"))
    endpoint = f"tcp/127.0.0.1:{zenoh_ports}"
    conf.insert_json5("listen/endpoints", json.dumps([endpoint]))
    conf.insert_json5("transport/auth/usrpwd/dictionary_file", json.dumps(str(DEPLOY / "credentials.txt")))
    session = zenoh.open(conf)
    yield endpoint
    session.close()


def _client(role: str, endpoint: str):
    return open_session(ZenohOptions(config_file=str(DEPLOY / f"client-{role}.json5"), connect=[endpoint]))


def _received(pub, inbox: queue.Queue, payload: bytes, tries: int = 15) -> bool:
    for _ in range(tries):
        pub.put(payload)
        try:
            inbox.get(timeout=0.2)
            return True
        except queue.Empty:
            pass
    return False


def test_only_the_agent_identity_can_command_the_robot(router):
    robot, agent, intruder = _client("robot", router), _client("agent", router), _client("viewer", router)
    try:
        inbox: queue.Queue = queue.Queue()
        subscribe(robot, keys.cmd_vel("tb3_1"), codecs.decode_twist, lambda k, v: inbox.put(v))
        time.sleep(0.3)
        stop = codecs.encode_twist(0.0, 0.0)
        assert _received(agent.declare_publisher(keys.cmd_vel("tb3_1")), inbox, stop), "the agent must get through"
        while not inbox.empty():
            inbox.get_nowait()
        spoof = codecs.encode_twist(0.22, 2.0)
        assert not _received(intruder.declare_publisher(keys.cmd_vel("tb3_1")), inbox, spoof, tries=8), \
            "a client with another identity must not reach cmd_vel"
        # The viewer is not muted altogether: it still reads what robots publish.
        scans: queue.Queue = queue.Queue()
        subscribe(intruder, keys.scan("tb3_1"), codecs.decode_scan, lambda k, v: scans.put(v))
        time.sleep(0.3)
        import numpy as np

        assert _received(robot.declare_publisher(keys.scan("tb3_1")), scans, codecs.encode_scan(np.ones(360), 0.0))
    finally:
        for s in (robot, agent, intruder):
            s.close()


def test_the_evaluation_identity_may_send_the_emergency_stop_zero_twist(router):
    """The service stops a robot whose agent hangs by publishing zero Twists itself (evaluation/estop.py)."""
    robot, evaluation, tracker = _client("robot", router), _client("evaluation", router), _client("tracker", router)
    try:
        inbox: queue.Queue = queue.Queue()
        subscribe(robot, keys.cmd_vel("tb3_1"), codecs.decode_twist, lambda k, v: inbox.put(v))
        time.sleep(0.3)
        stop = codecs.encode_twist(0.0, 0.0)
        assert _received(evaluation.declare_publisher(keys.cmd_vel("tb3_1")), inbox, stop), "the e-stop must get through"
        while not inbox.empty():
            inbox.get_nowait()
        assert not _received(tracker.declare_publisher(keys.cmd_vel("tb3_1")), inbox, stop, tries=8), \
            "no other role reaches cmd_vel"
    finally:
        for s in (robot, evaluation, tracker):
            s.close()


def test_wrong_password_is_refused(router, tmp_path, monkeypatch):
    monkeypatch.setenv("ARENA_ZENOH_CONNECT_TIMEOUT", "2")
    bad = tmp_path / "client-bad.json5"
    bad.write_text('{ mode: "client", transport: { auth: { usrpwd: { user: "agent", password: "guess" } } } }')
    with pytest.raises(ConnectionError, match="credentials"):
        open_session(ZenohOptions(config_file=str(bad), connect=[router]))


@pytest.fixture
def tls_router(zenoh_ports, tmp_path):
    import shutil
    import subprocess

    if not shutil.which("openssl"):
        pytest.skip("openssl is not installed: cannot make the example's certificates")
    work = tmp_path / "zenoh"
    shutil.copytree(DEPLOY, work)
    subprocess.run(["bash", str(work / "make-certs.sh"), "localhost"], check=True, capture_output=True)
    conf = zenoh.Config.from_file(str(work / "router-tls.json5"))
    conf.insert_json5("listen/endpoints", json.dumps([f"tls/127.0.0.1:{zenoh_ports}"]))
    for field in ("root_ca_certificate", "listen_private_key", "listen_certificate"):
        rel = json.loads(conf.get_json(f"transport/link/tls/{field}"))
        conf.insert_json5(f"transport/link/tls/{field}", json.dumps(str(work / rel)))
    session = zenoh.open(conf)
    yield work, f"tls/localhost:{zenoh_ports}"
    session.close()


def _tls_client(work, endpoint: str, role: str):
    """The example client config with ``role``'s certificate (as a lab would copy it per role)."""
    conf = (work / "client-tls-agent.json5").read_text()
    conf = conf.replace("agent-key.pem", f"{role}-key.pem").replace("agent.pem", f"{role}.pem")
    conf = conf.replace('"certs/', f'"{work}/certs/')
    path = work / f"client-tls-{role}.json5"
    path.write_text(conf)
    return open_session(ZenohOptions(config_file=str(path), connect=[endpoint]))


def test_tls_identities_decide_who_commands_the_robot(tls_router):
    work, endpoint = tls_router
    robot, agent, viewer = (_tls_client(work, endpoint, r) for r in ("robot", "agent", "viewer"))
    try:
        inbox: queue.Queue = queue.Queue()
        subscribe(robot, keys.cmd_vel("tb3_1"), codecs.decode_twist, lambda k, v: inbox.put(v))
        time.sleep(0.3)
        assert not _received(viewer.declare_publisher(keys.cmd_vel("tb3_1")), inbox, codecs.encode_twist(0.2, 0), tries=8)
        assert _received(agent.declare_publisher(keys.cmd_vel("tb3_1")), inbox, codecs.encode_twist(0.0, 0))
    finally:
        for s in (robot, agent, viewer):
            s.close()


def _answers(session, key: str) -> list[bytes]:
    replies = session.get(key, payload=json.dumps({"model": "dqn_general"}), timeout=1.0)
    return [r.ok.payload.to_bytes() for r in replies if r.ok is not None]


def test_only_the_service_selects_the_agents_model_and_only_the_agent_answers(router):
    agent, service, viewer = (_client(role, router) for role in ("agent", "evaluation", "viewer"))
    key = keys.agent_select("tb3_1")
    try:
        queryable = agent.declare_queryable(key, lambda q: q.reply(key, b'{"ok": true, "model": "dqn_general"}'))
        for _ in range(15):
            if _answers(service, key):
                break
            time.sleep(0.2)
        assert _answers(service, key) == [b'{"ok": true, "model": "dqn_general"}'], "the service must reach the agent"
        assert _answers(viewer, key) == [], "a client with another identity must not switch the agent's model"
        queryable.undeclare()
        viewer.declare_queryable(key, lambda q: q.reply(key, b'{"ok": true, "model": "dqn_general"}'))
        time.sleep(0.5)
        assert _answers(service, key) == [], "a client with another identity must not answer for the agent"
    finally:
        for s in (agent, service, viewer):
            s.close()
