"""Bounded input on the wire: each message type's size cap (the largest real message fits, one byte or beam more
does not), refused before decoding and counted by real subscribers over Zenoh on loopback; JSON nested too
deep refused without recursion; a failing callback logged once and then summarised, never a traceback per
message; the service's live state unharmed by a deep status; an oversized raw message never stored."""

from __future__ import annotations

import json
import logging
import queue
import time

import numpy as np
import pytest
import zenoh
from fastapi.testclient import TestClient
from helpers import TOKEN, wait_until

from evaluation.app import app_factory
from evaluation.runner import Runner
from evaluation.runner_config import RunnerConfig
from evaluation.schemas import Message, Plan, Point, Pose, SessionCreate, Slot
from evaluation.settings import Settings
from evaluation.trial_writer import TrialWriter
from wire import codecs, keys, limits
from wire.codecs import DecodeError
from wire.session import open_session
from wire.subscriber import CallbackErrors, MalformedCounter, decode_json, subscribe

T = 1.7e9
FRAME = "f" * limits.MAX_FRAME_ID  # the longest frame id a header may carry
HUGE_SCAN = 10_000_000  # beams: a 40 MB scan


def _scan(beams: int, intensities: int = 0, frame_id: str = "base_scan") -> bytes:
    t = codecs.typestore().types
    msg = t[codecs.LASER_SCAN](
        header=codecs.header(T, frame_id), angle_min=0.0, angle_max=6.28, angle_increment=6.28 / beams,
        time_increment=0.0, scan_time=0.2, range_min=0.12, range_max=3.5,
        ranges=np.full(beams, 2.0, np.float32), intensities=np.ones(intensities, np.float32))
    return codecs.encode(msg, codecs.LASER_SCAN)


def _battery() -> bytes:
    """The largest BatteryState: every cell voltage and temperature, the longest texts."""
    t = codecs.typestore().types
    cells = np.full(limits.MAX_BATTERY_CELLS, 3.8, np.float32)
    text = "s" * limits.MAX_BATTERY_TEXT
    msg = t[codecs.BATTERY_STATE](
        header=codecs.header(T, FRAME), voltage=11.4, temperature=30.0, current=-1.0, charge=1.0, capacity=1.8,
        design_capacity=1.8, percentage=0.5, power_supply_status=2, power_supply_health=1, power_supply_technology=3,
        present=True, cell_voltage=cells, cell_temperature=cells.copy(), location=text, serial_number=text)
    return codecs.encode(msg, codecs.BATTERY_STATE)


def _nested(depth: int) -> bytes:
    return ('{"state": "driving", "x": ' + "[" * depth + "]" * depth + "}").encode()


def test_the_largest_real_message_of_each_type_fits_its_cap_and_more_is_refused():
    largest = {
        codecs.TWIST: codecs.encode_twist(0.22, 2.84),
        codecs.POSE_STAMPED: codecs.encode_pose_stamped(1.0, 2.0, 0.5, T, FRAME),
        codecs.ODOMETRY: codecs.encode_odom(1.0, 2.0, 0.5, 0.1, 0.2, T, FRAME, FRAME),
        codecs.LASER_SCAN: _scan(limits.MAX_SCAN_BEAMS, limits.MAX_SCAN_BEAMS, FRAME),
        codecs.BATTERY_STATE: _battery(),
        codecs.COMPRESSED_IMAGE: codecs.encode_compressed_image(bytes(limits.MAX_IMAGE_BYTES), T, "j" * limits.MAX_FORMAT,
                                                                  FRAME),
    }
    for typename, payload in largest.items():
        cap = limits.MAX_BYTES[typename]
        assert cap - 3 <= len(payload) <= cap, (typename, len(payload), cap)  # tight: 3 bytes of CDR end padding
        codecs.decode(payload, typename)
        with pytest.raises(DecodeError, match="over the cap"):
            codecs.decode(payload + bytes(cap + 1 - len(payload)), typename)
    with pytest.raises(DecodeError, match="ranges, over the cap"):  # fits in bytes without intensities, not in beams
        codecs.decode_scan(_scan(limits.MAX_SCAN_BEAMS + 1))
    assert len(codecs.decode_scan(_scan(720)).ranges) == 720  # a 0.5-degree scanner


def test_a_40_mb_scan_is_refused_before_decoding():
    payload = _scan(HUGE_SCAN)
    assert len(payload) > 40e6
    started = time.perf_counter()
    with pytest.raises(DecodeError, match=f"payload of {len(payload)} bytes is over the cap"):
        codecs.decode_scan(payload)
    assert time.perf_counter() - started < 0.05  # decoding 40 MB takes far longer


@pytest.mark.parametrize("depth", [300, 900, 30_000])
def test_deep_json_is_refused_without_recursion(depth):
    with pytest.raises(DecodeError, match=f"nested {depth + 1} deep"):
        decode_json(_nested(depth))


def test_json_depth_ignores_brackets_in_strings_and_caps_apply_at_the_edge():
    assert decode_json(_nested(limits.MAX_JSON_DEPTH - 1))["state"] == "driving"  # the object is one level
    assert limits.json_depth(json.dumps({"s": "[[[{{{\\\"[[", "a": [[1], {"b": []}]}).encode()) == 4
    at_cap = json.dumps({"pad": "x" * (limits.MAX_JSON_BYTES - 11)}).encode()
    assert len(at_cap) == limits.MAX_JSON_BYTES and decode_json(at_cap)
    with pytest.raises(DecodeError, match="over the cap"):
        decode_json(at_cap + b" ")


def test_caps_follow_the_key_a_subscriber_declares():
    assert limits.max_payload("**/scan") == limits.max_payload(keys.scan("tb3_1")) == limits.MAX_BYTES[codecs.LASER_SCAN]
    assert limits.max_payload(keys.cmd_vel()) == limits.MAX_BYTES[codecs.TWIST]
    assert limits.max_payload(keys.camera_image()) == limits.MAX_BYTES[codecs.COMPRESSED_IMAGE]
    assert limits.max_payload(keys.sim_truth("tb3_1")) == limits.MAX_BYTES[codecs.ODOMETRY]
    assert limits.max_payload("**/battery_state") == limits.MAX_BYTES[codecs.BATTERY_STATE]
    assert limits.max_payload("arena/**/agent/status") == limits.max_payload(keys.agent_control()) == limits.MAX_JSON_BYTES
    assert limits.max_payload("elsewhere/thing") == limits.DEFAULT_BYTES


@pytest.fixture
def sessions(zenoh_ports):
    a, b = open_session(), open_session()
    yield a, b
    b.close()
    a.close()


def test_subscribers_refuse_and_count_oversized_and_deep_payloads(sessions):
    sender, listener = sessions
    counter = MalformedCounter()
    scans: queue.Queue = queue.Queue()
    statuses: queue.Queue = queue.Queue()
    subscribe(listener, "**/scan", lambda b: (len(b), codecs.decode_scan(b)), lambda _k, v: scans.put(v), counter)
    subscribe(listener, "arena/**/agent/status", decode_json, lambda _k, v: statuses.put(v), counter)
    time.sleep(0.5)  # the subscribers reach the sender
    sender.put(keys.scan("tb3_1"), _scan(HUGE_SCAN), congestion_control=zenoh.CongestionControl.BLOCK)  # not dropped
    for depth in (300, 900):
        sender.put(keys.agent_status("tb3_1"), _nested(depth))
    sender.put(keys.scan("tb3_1"), _scan(360))
    sender.put(keys.agent_status("tb3_1"), _nested(2))
    size, scan = scans.get(timeout=10)
    assert len(scan.ranges) == 360 and statuses.get(timeout=10)["state"] == "driving"
    wait_until(lambda: counter.total() == 3, 10, "three refusals")
    assert counter.snapshot() == {keys.scan("tb3_1"): 1, keys.agent_status("tb3_1"): 2}
    assert scans.empty() and statuses.empty()


def test_a_failing_callback_is_logged_once_then_summarised_without_tracebacks(sessions, caplog):
    sender, listener = sessions
    clock = [0.0]
    errors = CallbackErrors(period=30.0, clock=lambda: clock[0])
    calls: queue.Queue = queue.Queue()

    def recurse(n: int) -> int:
        return recurse(n + 1) + 1

    def callback(_key, value) -> None:
        calls.put(value)
        recurse(0)  # RecursionError, ~1,000 frames deep

    subscribe(listener, keys.agent_status("tb3_1"), decode_json, callback, errors=errors)
    time.sleep(0.5)
    with caplog.at_level(logging.ERROR, logger="wire.subscriber"):
        for i in range(40):
            if i == 30:
                wait_until(lambda: calls.qsize() == 30, 10, "30 callbacks")
                clock[0] = 31.0  # the summary period has passed
            sender.put(keys.agent_status("tb3_1"), json.dumps({"i": i}))
        wait_until(lambda: calls.qsize() == 40, 10, "40 callbacks")
    lines = [r for r in caplog.records if r.name == "wire.subscriber"]
    assert len(lines) == 2, [r.getMessage() for r in lines]
    assert all(r.exc_info is None and "\n" not in r.getMessage() for r in lines)
    assert "RecursionError" in lines[0].getMessage()
    assert "failed 30 more times" in lines[1].getMessage()  # 29 silent ones and the one that made it due


def test_a_deep_status_leaves_the_services_live_state_intact(store, tmp_path, sessions):
    """A status 300 deep made /api/live/state answer 500 until a new status replaced it; 900 deep made every
    message log a RecursionError. Both are refused at the subscriber, the last good status stays served."""
    sender, _ = sessions
    runner = Runner(store, open_session(), RunnerConfig(sim=True))  # the app closes it, and its session
    app = app_factory(Settings(data_dir=tmp_path, token=TOKEN, static_dir=None), runner=runner, store=store)
    key = keys.agent_status("")  # the default namespace, always followed
    with TestClient(app, client=("127.0.0.1", 40000), headers={"Authorization": f"Bearer {TOKEN}"}) as client:
        def refused() -> int:
            return client.get("/api/health").json()["malformed"].get(key, 0)

        def served() -> dict | None:
            r = client.get("/api/live/state")
            return (((r.json()["robots"].get("") or {}).get("agent") or {}).get("status")
                    if r.status_code == 200 else {"status_code": r.status_code})

        good = {"state": "driving", "reason": ""}
        time.sleep(0.5)
        sender.put(key, json.dumps(good))
        wait_until(served, 10, "the agent's status")
        before = refused()
        for n, depth in enumerate((300, 900), 1):
            sender.put(key, _nested(depth))
            wait_until(lambda n=n: refused() == before + n or served() != good, 10, f"the {depth}-deep status handled")
            assert served() == good
            assert refused() == before + n


def test_the_writer_refuses_an_oversized_raw_message(store):
    session = store.create_session(SessionCreate(name="big", world="stage1", algorithm="dqn", robot_namespace="tb3_1"),
                                   Plan(goals=[Point(x=1.0, y=1.0)], trials_per_goal=1))
    trial = store.create_trial(session.id, Slot(goal_index=0, repetition=0), Pose(x=0.0, y=0.0)).id
    writer = TrialWriter(store, flush_interval=0.05)
    huge = _scan(HUGE_SCAN)
    for _ in range(3):
        writer.message(trial, Message(T, "scan", codecs.LASER_SCAN, huge))
    writer.message(trial, Message(T, "scan", codecs.LASER_SCAN, _scan(360)))
    writer.close()
    assert writer.refused == 3
    assert [len(m.data) for m in store.messages(trial)] == [len(_scan(360))]
