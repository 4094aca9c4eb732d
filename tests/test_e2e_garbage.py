"""Bad input on every key any part of the running system listens to: random bytes, truncated messages and
well-formed messages of the wrong type, sent while a trial runs. The parts are the real processes (virtual
robot with its camera, tracker, agent, evaluation service) over embedded Zenoh on loopback."""

from __future__ import annotations

import json
import math
import threading
import time
from collections import Counter

import cv2
import numpy as np
import pytest
import zenoh
from e2e_helpers import finished_trials, start_next_trial
from helpers import free_port, shipped_model, wait_until

from arena.pipeline import Pipeline
from wire import codecs, keys
from wire.codecs import DecodeError
from wire.session import open_session
from wire.subscriber import decode_json

NS = "tb3_1"
WORLD = "stage1"
GOALS = [(-1.0, 1.0), (1.0, -1.0)]
FLOOD_S = 4.0
VALID = ("success", "collision", "timeout")
T = 1.7e9  # a plausible stamp for the messages we forge

CDR_KEYS = {  # key -> (message type on it, the decoder its subscribers use)
    keys.cmd_vel(NS): (codecs.TWIST, codecs.decode_twist),
    keys.scan(NS): (codecs.LASER_SCAN, codecs.decode_scan),
    keys.odom(NS): (codecs.ODOMETRY, codecs.decode_odom),
    keys.goal_pose(NS): (codecs.POSE_STAMPED, codecs.decode_pose_stamped),
    keys.tracked_pose(NS): (codecs.POSE_STAMPED, codecs.decode_pose_stamped),
    keys.camera_image(): (codecs.COMPRESSED_IMAGE, codecs.decode_compressed_image),
}
SERVICE_KEYS = [keys.cmd_vel(NS), keys.scan(NS), keys.odom(NS), keys.tracked_pose(NS), keys.agent_status(NS),
                keys.tracker_status(NS), keys.sim_event(NS)]
AGENT_KEYS = [keys.scan(NS), keys.goal_pose(NS), keys.tracked_pose(NS), keys.tracker_status(NS), keys.agent_control(NS)]
JSON_SAMPLES = {  # key -> a message of its kind, sent truncated there and whole on the other JSON keys
    keys.agent_status(NS): {"namespace": NS, "state": "driving", "reason": "", "goal": [0.5, 0.5], "malformed": 0},
    keys.tracker_status(NS): {"state": "tracking", "valid": True, "x": 0.5, "y": 0.5, "yaw": 0.0, "stamp": T},
    keys.sim_event(NS): {"type": "command_timeout", "t": T},
    keys.agent_control(NS): {"command": "stop"},  # truncated only: whole, it is a valid command
}
NOT_OBJECTS = [b"[1, 2, 3]", b'"stop"', b"42", b"null", b"true"]
RESET_REFUSED = [b'{"x": 0.5, "y"', b"[0.5, 0.5]", b"42", b'"spawn"', b'{"x": "left"}', b'{"x": null}',
                 b'{"x": NaN, "y": 0.0}', b'{"x": 50.0, "y": 0.0}']


def _jpeg(width: int, height: int) -> bytes:
    ok, data = cv2.imencode(".jpg", np.full((height, width, 3), 128, np.uint8))
    assert ok
    return data.tobytes()


def _messages() -> dict[str, bytes]:
    """One well-formed message of each ROS type."""
    return {codecs.TWIST: codecs.encode_twist(0.1, 0.5),
            codecs.LASER_SCAN: codecs.encode_scan(np.full(360, 2.0, np.float32), T),
            codecs.ODOMETRY: codecs.encode_odom(0.5, 0.5, 0.0, 0.1, 0.0, T),
            codecs.POSE_STAMPED: codecs.encode_pose_stamped(0.5, 0.5, 0.0, T),
            codecs.COMPRESSED_IMAGE: codecs.encode_compressed_image(_jpeg(64, 48), T)}


def _random(rng: np.random.Generator, n: int) -> list[bytes]:
    """Random bytes; every other one behind a valid CDR header, so it gets past that check to the decoder."""
    return [(b"\x00\x01\x00\x00" if i % 2 else b"") + rng.bytes(int(rng.integers(8, 400))) for i in range(n)]


def _truncated(message: bytes, rng: np.random.Generator, n: int) -> list[bytes]:
    return [message[:k] for k in sorted(set(rng.integers(1, len(message), n).tolist()))]


def _decodes(decoder, payload: bytes) -> bool:
    try:
        decoder(payload)
    except DecodeError:
        return False
    return True


def _flood_items(rng: np.random.Generator) -> tuple[list[tuple[str, bytes]], list[tuple[str, bytes]]]:
    """(key, payload) pairs no subscriber of that key may act on: the malformed ones (no decoder of that key
    accepts them, so every one must be counted) and the well-formed ones of the wrong type or content."""
    messages = _messages()
    malformed_items, wrong = [], []
    for key, (typename, decoder) in CDR_KEYS.items():
        payloads = (_random(rng, 8) + _truncated(messages[typename], rng, 8)
                    + [m for t, m in messages.items() if t != typename])
        malformed = [p for p in payloads if not _decodes(decoder, p)]  # random bytes that form a message aren't garbage
        assert len(malformed) >= len(payloads) - 2, f"{key}: too many random payloads decode"
        malformed_items += [(key, p) for p in malformed]
    # Well-formed frames the tracker cannot use: not a JPEG, and a JPEG of the wrong size.
    wrong += [(keys.camera_image(), codecs.encode_compressed_image(rng.bytes(2000), T)),
              (keys.camera_image(), messages[codecs.COMPRESSED_IMAGE])]
    for key, sample in JSON_SAMPLES.items():
        not_json = _random(rng, 6) + _truncated(json.dumps(sample).encode(), rng, 6) + [messages[codecs.TWIST]]
        assert not any(_decodes(decode_json, p) for p in not_json)
        malformed_items += [(key, p) for p in not_json]
        others = [json.dumps(s).encode() for k, s in JSON_SAMPLES.items() if k not in (key, keys.agent_control(NS))]
        wrong += [(key, p) for p in NOT_OBJECTS + others]
    return malformed_items, wrong


class Flood(threading.Thread):
    """Sends every item round-robin for ``seconds``, and the reset queryable its garbage once per round.
    Puts block rather than drop under congestion, so every payload reaches every subscriber."""

    def __init__(self, session, items: list[tuple[str, bytes]], resets: list[bytes], seconds: float) -> None:
        super().__init__(name="flood", daemon=True)
        self.session, self.items, self.resets, self.seconds = session, items, resets, seconds
        self.rounds = 0
        self.reset_answers: list[dict] = []
        self.error: BaseException | None = None

    def run(self) -> None:
        try:
            end = time.monotonic() + self.seconds
            while time.monotonic() < end:
                for key, payload in self.items:
                    self.session.put(key, payload, congestion_control=zenoh.CongestionControl.BLOCK)
                    time.sleep(0.002)
                for payload in self.resets:
                    replies = list(self.session.get(keys.sim_reset(NS), payload=payload, timeout=5.0))
                    self.reset_answers += [json.loads(r.ok.payload.to_bytes()) if r.ok else {"error": True}
                                           for r in replies] or [{"unanswered": payload.decode(errors="replace")}]
                self.rounds += 1
        except BaseException as exc:  # surfaced by the test
            self.error = exc


def _live(pipe: Pipeline) -> dict:
    return pipe.api.get(f"/api/live/state?robot={NS}")["robots"].get(NS, {})


def _agent_malformed(pipe: Pipeline) -> int:
    return _live(pipe)["agent"]["status"]["malformed"]


def _tracker_source_faults(pipe: Pipeline) -> dict:
    return _live(pipe)["tracker"]["status"]["source"]["faults"]


@pytest.fixture
def pipe(zenoh_ports, tmp_path):
    with Pipeline(tmp_path / "data", port=free_port(), speed=2.0) as p:
        yield p


def test_garbage_on_every_key_is_counted_and_no_part_crashes_or_stalls(pipe):
    """Proves: malformed and wrong-type payloads on every subscribed key, and garbage reset requests, are
    rejected and counted where each part reports them (service per key, agent total, tracker source faults,
    robot log, refused resets); every part stays up, the trial under fire ends validly and the next one runs."""
    model = shipped_model("ddqn_stage1")
    rng = np.random.default_rng(7)
    malformed_items, wrong_items = _flood_items(rng)
    resets = RESET_REFUSED + _random(rng, 4) + [codecs.encode_twist(0.0, 0.0)]
    pipe.start_service(pose="tracker")
    pipe.start_scene(WORLD)
    pipe.start_agent(model, pose="tracker")
    session = pipe.api.post("/api/sessions", {"name": "garbage", "world": WORLD, "algorithm": "ddqn",
                                              "robot_namespace": NS, "trials_per_goal": 1,
                                              "goals": [{"x": x, "y": y} for x, y in GOALS]})
    start_next_trial(pipe, session["id"])
    wait_until(lambda: (_live(pipe).get("agent") or {}).get("status"), 10, "the agent's status", period=0.2,
               check=pipe.check_alive)
    agent_before = _agent_malformed(pipe)

    sender = open_session()
    try:
        flood = Flood(sender, malformed_items + wrong_items, resets, FLOOD_S)
        flood.start()
        flood.join(FLOOD_S + 60)
    finally:
        sender.close()
    assert not flood.is_alive() and flood.error is None, flood.error
    time.sleep(1.5)  # the parts publish their statuses at least every 0.5 s
    pipe.check_alive()

    sent = Counter({k: n * flood.rounds for k, n in Counter(k for k, _ in malformed_items).items()})
    counted = pipe.api.get("/api/health")["malformed"]
    not_objects = Counter({k: len(NOT_OBJECTS) * flood.rounds for k in JSON_SAMPLES})  # the service wants objects
    assert {k: counted.get(k, 0) for k in SERVICE_KEYS} == {k: (sent + not_objects)[k] for k in SERVICE_KEYS}
    assert _agent_malformed(pipe) - agent_before == sum(sent[k] for k in AGENT_KEYS)
    faults = _tracker_source_faults(pipe)
    assert faults.get("malformed message") == sent[keys.camera_image()]
    assert faults.get("corrupt frame", 0) > 0 and faults.get("wrong size", 0) > 0  # frames: only the newest is read
    assert any(f"malformed payload on {keys.cmd_vel(NS)}" in line for line in pipe.live["robot"].lines)
    assert flood.reset_answers and all(a.get("ok") is False for a in flood.reset_answers), flood.reset_answers

    done = wait_until(lambda: finished_trials(pipe, session["id"]), 150, "the session to finish", period=0.2,
                      check=pipe.check_alive)
    assert [t["outcome"] for t in done] and all(t["outcome"] in VALID for t in done), [t["outcome"] for t in done]
    assert sorted(t["goal_index"] for t in done) == [0, 1]
    for trial in done:
        start = (trial["start"]["x"], trial["start"]["y"])
        assert math.dist(start, (0.0, 0.0)) < 0.15, f"trial {trial['id']} started at {start}, not at the spawn"
    pipe.check_alive()



def _folder_bytes(path) -> int:
    return sum(p.stat().st_size for p in path.rglob("*") if p.is_file())


def test_oversized_scans_and_deep_statuses_during_a_trial_are_refused_not_stored(pipe):
    """Proves: three 40 MB scans sent during a trial are refused by the service and the agent before decoding
    (counted per key) and never stored (the data folder grew from 4.5 to 161 MB); agent statuses nested 300
    and 900 deep are refused (one made /api/live/state answer 500, the other logged a RecursionError traceback
    per message); the live state keeps answering with the agent's real status and the trial ends validly."""
    model = shipped_model("ddqn_stage1")
    pipe.start_service(pose="tracker")
    pipe.start_scene(WORLD)
    pipe.start_agent(model, pose="tracker")
    session = pipe.api.post("/api/sessions", {"name": "oversized", "world": WORLD, "algorithm": "ddqn",
                                              "robot_namespace": NS, "trials_per_goal": 1,
                                              "goals": [{"x": x, "y": y} for x, y in GOALS[:1]]})
    start_next_trial(pipe, session["id"])
    wait_until(lambda: (_live(pipe).get("agent") or {}).get("status"), 10, "the agent's status", period=0.2,
               check=pipe.check_alive)
    agent_before = _agent_malformed(pipe)
    size_before = _folder_bytes(pipe.data_dir)
    huge = codecs.encode_scan(np.full(10_000_000, 2.0, np.float32), T)  # 40 MB
    deep = [('{"state": "driving", "x": ' + "[" * d + "]" * d + "}").encode() for d in (300, 900)]

    sender = open_session()
    try:
        for _ in range(3):
            sender.put(keys.scan(NS), huge, congestion_control=zenoh.CongestionControl.BLOCK)
        for payload in deep:
            sender.put(keys.agent_status(NS), payload, congestion_control=zenoh.CongestionControl.BLOCK)
    finally:
        sender.close()
    def refused() -> tuple[int, int]:
        malformed = pipe.api.get("/api/health")["malformed"]
        return malformed.get(keys.scan(NS), 0), malformed.get(keys.agent_status(NS), 0)

    wait_until(lambda: refused() == (3, 2), 20, "the service to refuse every oversized payload", period=0.2,
               check=pipe.check_alive, detail=lambda: f"refused (scans, statuses): {refused()}")
    time.sleep(1.0)  # the agent publishes its status at least every 0.5 s
    status = _live(pipe)["agent"]["status"]
    assert status["namespace"] == NS and status["malformed"] - agent_before == 3

    done = wait_until(lambda: finished_trials(pipe, session["id"]), 120, "the trial to finish", period=0.2,
                      check=pipe.check_alive)
    assert [t["outcome"] for t in done] and all(t["outcome"] in VALID for t in done)
    camera = sum(pipe.api.get(f"/api/trials/{t['id']}/camera")["bytes"] for t in done)  # frames recorded by design
    grown = _folder_bytes(pipe.data_dir) - size_before - camera
    assert grown < 5e6, f"the data folder grew by {grown / 1e6:.1f} MB besides {camera / 1e6:.1f} MB of camera frames"
    assert not any("Traceback" in line for line in pipe.live["serve"].lines)
