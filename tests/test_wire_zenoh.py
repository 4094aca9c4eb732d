"""Real Zenoh sessions on loopback: two processes exchange cmd_vel/scan; bad payloads are survived."""

from __future__ import annotations

import queue
import signal
import subprocess
import time

import pytest
from helpers import PYTHON, REPO

from wire import codecs, keys
from wire.session import ZenohOptions, build_config, open_session
from wire.subscriber import MalformedCounter, subscribe


def test_two_processes_exchange_cmd_vel_and_scan(zenoh_ports):
    proc = subprocess.Popen([PYTHON, str(REPO / "tests/procs/scan_echo.py"), "tb3_1"],
                            stdout=subprocess.PIPE, text=True, cwd=REPO)
    try:
        assert proc.stdout.readline().strip() == "ready"
        session = open_session()
        scans: queue.Queue = queue.Queue()
        subscribe(session, keys.scan("tb3_1"), codecs.decode_scan, lambda k, s: scans.put((k, s)))
        pub = session.declare_publisher(keys.cmd_vel("tb3_1"))
        deadline = time.monotonic() + 15
        got = None
        while got is None and time.monotonic() < deadline:  # the mesh forms within a few retry periods
            pub.put(codecs.encode_twist(0.15, 0.75))
            try:
                got = scans.get(timeout=0.3)
            except queue.Empty:
                pass
        assert got is not None, "no scan came back over Zenoh"
        key, scan = got
        assert key == "tb3_1/scan" and len(scan.ranges) == 360 and float(scan.ranges[0]) == pytest.approx(0.75)
        session.close()
    finally:
        proc.send_signal(signal.SIGTERM)
        out, _ = proc.communicate(timeout=10)
    assert proc.returncode == 0 and "closed" in out, "the node must close its session cleanly on SIGTERM"


def test_malformed_payloads_are_counted_and_subscriber_keeps_working(zenoh_ports):
    a, b = open_session(), open_session()
    try:
        counter = MalformedCounter()
        good: queue.Queue = queue.Queue()
        subscribe(b, "tb3_9/cmd_vel", codecs.decode_twist, lambda k, v: good.put(v), counter=counter)
        pub = a.declare_publisher("tb3_9/cmd_vel")
        deadline = time.monotonic() + 10
        while good.empty() and time.monotonic() < deadline:
            pub.put(codecs.encode_twist(0.0, 0.0))
            time.sleep(0.1)
        assert not good.empty(), "sessions never met"
        for bad in (b"", b"\x00\x01\x00\x00x", codecs.encode_pose_stamped(0, 0, 0, 0.0), b"\xff" * 100):
            pub.put(bad)
        pub.put(codecs.encode_twist(0.15, 1.5))
        deadline = time.monotonic() + 5
        last = None
        while last != (0.15, 1.5) and time.monotonic() < deadline:
            last = good.get(timeout=10.0)
        assert last == (0.15, 1.5)
        assert counter.snapshot() == {"tb3_9/cmd_vel": 4}
    finally:
        a.close()
        b.close()


def test_keys_follow_the_ros2dds_bridge_scheme():
    assert keys.cmd_vel() == "cmd_vel" and keys.cmd_vel("tb3_1") == "tb3_1/cmd_vel"
    assert keys.cmd_vel("/tb3_1/") == "tb3_1/cmd_vel"
    assert keys.camera_image() == "camera/image_raw/compressed"
    assert keys.agent_status("tb3_1") == "arena/tb3_1/agent/status" and keys.agent_status() == "arena/_/agent/status"
    assert keys.namespace_of("tb3_2/scan", "scan") == "tb3_2" and keys.namespace_of("scan", "scan") == ""
    for bad in ("tb3 1", "1robot", "a/*", "x/**"):
        with pytest.raises(ValueError):
            keys.cmd_vel(bad)


def test_embedded_config_is_loopback_peer_without_multicast(zenoh_ports):
    import json

    conf = json.loads(build_config(ZenohOptions()).get_json("listen/endpoints"))
    assert conf == [f"tcp/127.0.0.1:{zenoh_ports}"]
    assert json.loads(build_config(ZenohOptions()).get_json("scouting/multicast/enabled")) is False
    client = build_config(ZenohOptions(connect=["tcp/10.0.0.5:7447"]))
    assert json.loads(client.get_json("mode")) == "client"
    assert json.loads(client.get_json("connect/endpoints")) == ["tcp/10.0.0.5:7447"]
