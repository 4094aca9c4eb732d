"""`arena foxglove`: the real node against real Zenoh peers on loopback (the virtual robot with its camera, and
real CDR and JSON messages published here as the tracker, the agent and the evaluation service publish them),
watched by the client Foxglove itself is built on: a browser's WebSocket (headless Chromium, through
bench/foxglove_client.py; the SDK's server refuses a client that offers only the old `foxglove.websocket.v1`).
Every advertised channel is checked (topic, encoding, schema name) and messages of each are decoded: the
protobuf ones with the schema the server advertised (a FileDescriptorSet), the JSON ones parsed. The shipped
layout is the one the node's topics give."""

from __future__ import annotations

import base64
import json
import math
import socket
import threading
import time

import cv2
import numpy as np
import pytest
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from helpers import PYTHON, REPO, free_port
from web_stack import NS, Process, needs_chromium

from bench.foxglove_client import loopback_origin, watch
from domain.world import load_world
from viewer import topics
from viewer.layout import layout_json
from wire import codecs, keys
from wire.session import ZenohOptions, open_session

pytestmark = needs_chromium

ROBOT = {"tracked_pose": ("protobuf", "foxglove.PoseInFrame"), "odom": ("protobuf", "foxglove.PoseInFrame"),
         "scan": ("protobuf", "foxglove.LaserScan"), "goal_pose": ("protobuf", "foxglove.PoseInFrame"),
         "trajectory": ("protobuf", "foxglove.SceneUpdate"), "trial_state": ("json", "arena.TrialState")}
SHARED = {topics.TF: ("protobuf", "foxglove.FrameTransforms"), topics.WORLD: ("protobuf", "foxglove.SceneUpdate"),
          topics.TRIAL_EVENTS: ("json", "arena.TrialEvent"),
          "/camera/image_raw/compressed": ("protobuf", "foxglove.CompressedImage")}
GOAL = (1.0, 0.5)
TRIAL = {"type": "trial_started", "ns": NS, "trial_id": 7, "session_id": 3, "goal": list(GOAL), "state": "running",
         "outcome": None}


def start_node(*args: str) -> Process:
    node = Process([PYTHON, "-m", "arena.cli", "foxglove", *args])
    node.wait_for_line("ready", timeout=90)
    return node


@pytest.fixture
def origin():
    with loopback_origin() as url:
        yield url


def decoder(channel: dict):
    """The message class of a protobuf channel, built from the schema the server advertised."""
    assert channel["schemaEncoding"] == "protobuf", channel
    files = descriptor_pb2.FileDescriptorSet.FromString(base64.b64decode(channel["schema"]))
    pool = descriptor_pool.DescriptorPool()
    for f in files.file:
        pool.Add(f)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(channel["schemaName"]))


def messages(seen: dict, topic: str) -> list:
    channel = next(c for c in seen["channels"] if c["topic"] == topic)
    payloads = [base64.b64decode(p) for p in seen["got"].get(topic, [])]
    if channel["encoding"] == "json":
        return [json.loads(p) for p in payloads]
    cls = decoder(channel)
    return [cls.FromString(p) for p in payloads]


def yaw_of(q) -> float:
    return math.atan2(2 * (q.w * q.z + q.x * q.y), 1 - 2 * (q.y * q.y + q.z * q.z))


class Publisher:
    """The tracker, the agent and the evaluation service as the node hears them: real CDR and JSON on their
    keys. ``poses()`` runs in a thread: the tracked pose moving 5 cm per step along x, 20 per second."""

    def __init__(self) -> None:
        self.session = open_session(ZenohOptions())
        self.stop = threading.Event()
        self.last: tuple[float, float, float] | None = None

    def put_json(self, key: str, value: dict) -> None:
        self.session.put(key, json.dumps(value))

    def poses(self, ns: str = NS, trial_at: int | None = None) -> None:
        i = 0
        while not self.stop.is_set():
            x, y, yaw = -0.5 + 0.05 * (i % 20), -0.25, 0.3
            self.session.put(keys.tracked_pose(ns), codecs.encode_pose_stamped(x, y, yaw, time.time()))
            if i % 4 == 0:
                self.put_json(keys.agent_status(ns), {"namespace": ns, "state": "driving", "distance_to_goal": 1.6})
                self.put_json(keys.tracker_status(ns), {"state": "tracking", "valid": True, "fps": 30.0})
            if i == trial_at:
                self.put_json(keys.trial_events(), TRIAL)
            i += 1
            time.sleep(0.05)

    def odometry(self, ns: str, pose: tuple[float, float, float]) -> None:
        while not self.stop.is_set():
            self.session.put(keys.odom(ns), codecs.encode_odom(*pose, 0.1, 0.0, time.time()))
            time.sleep(0.05)

    def close(self) -> None:
        self.stop.set()
        self.session.close()


@pytest.fixture
def publisher(zenoh_ports):
    pub = Publisher()
    yield pub
    pub.close()


def test_foxglove_serves_every_channel_in_foxglove_schemas(zenoh_ports, stack, publisher, page, origin):
    stack.robot("--camera")  # scan, odom and 1280 x 720 JPEG frames of stage1, with tb3_1 at the spawn (0, 0)
    port = free_port()
    # Every robot seen; stage2's walls and cylinders drawn (what the robot runs in does not matter to the drawing).
    node = start_node("--port", str(port), "--world", "stage2")
    try:
        # Sent before any client connects: the world, the goal and the trial state must reach it when it subscribes.
        publisher.session.put(keys.goal_pose(NS), codecs.encode_pose_stamped(*GOAL, 0.0, time.time()))
        publisher.put_json(keys.trial_events(), TRIAL)
        publisher.session.put(keys.tracked_pose("tb3_2"), codecs.encode_pose_stamped(0.1, 0.2, 0.0, time.time()))
        # The same trial event again 1 s into the poses, while the client listens (trial events are not latched).
        threading.Thread(target=publisher.poses, kwargs={"trial_at": 20}, daemon=True).start()
        want = [topics.robot_topic(NS, name) for name in ROBOT] + list(SHARED)
        seen = watch(page, origin, port, want, min_s=3.0)
    finally:
        node.stop()
    assert seen["why"] == "all", f"no message on {sorted(set(want) - set(seen['counts']))}:\n{node.output()}"
    assert seen["protocol"] == "foxglove.sdk.v1" and seen["serverInfo"]["name"] == "arena"

    advertised = {c["topic"]: (c["encoding"], c["schemaName"]) for c in seen["channels"]}
    expected = SHARED | {topics.robot_topic(ns, name): kind for ns in (NS, "tb3_2") for name, kind in ROBOT.items()}
    assert advertised == expected
    for c in seen["channels"]:
        assert c["schemaEncoding"] == ("protobuf" if c["encoding"] == "protobuf" else "jsonschema"), c

    t = lambda name: topics.robot_topic(NS, name)  # noqa: E731
    image = messages(seen, "/camera/image_raw/compressed")[0]
    assert image.format == "jpeg" and image.data[:2] == b"\xff\xd8"
    assert cv2.imdecode(np.frombuffer(image.data, np.uint8), cv2.IMREAD_COLOR).shape == (720, 1280, 3)

    scan = messages(seen, t("scan"))[0]
    assert scan.frame_id == f"{NS}/base_link" and len(scan.ranges) == 360
    assert scan.start_angle == 0 and scan.end_angle == pytest.approx(math.radians(359))
    ranges = np.asarray(scan.ranges)
    returns = ranges[np.isfinite(ranges)]  # no-returns are NaN, which Foxglove does not draw
    assert len(returns) > 300 and returns.min() >= 0.12 and returns.max() <= 3.5
    assert scan.pose.position.x == pytest.approx(-0.032)

    odom = messages(seen, t("odom"))[0]
    assert odom.frame_id == "map" and abs(odom.pose.position.x) < 0.05 and abs(odom.pose.position.y) < 0.05

    poses = messages(seen, t("tracked_pose"))
    assert poses and all(p.frame_id == "map" and p.pose.position.y == pytest.approx(-0.25) for p in poses)
    assert yaw_of(poses[0].pose.orientation) == pytest.approx(0.3)

    transforms = [tf for m in messages(seen, topics.TF) for tf in m.transforms]
    frames = {(tf.parent_frame_id, tf.child_frame_id) for tf in transforms}
    assert ("map", f"{NS}/base_link") in frames and frames <= {("map", f"{NS}/base_link"), ("map", "tb3_2/base_link")}
    mine = [tf for tf in transforms if tf.child_frame_id == f"{NS}/base_link"]
    assert all(tf.translation.y == pytest.approx(-0.25) and yaw_of(tf.rotation) == pytest.approx(0.3) for tf in mine)

    goal = messages(seen, t("goal_pose"))[0]
    assert (goal.frame_id, goal.pose.position.x, goal.pose.position.y) == ("map", *GOAL)

    world = load_world("stage2")
    scene = messages(seen, topics.WORLD)[0]
    (entity,) = scene.entities
    assert entity.id == "world" and entity.frame_id == "map"
    assert len(entity.cubes) == len(world.walls) and len(entity.cylinders) == len(world.cylinders) > 0
    assert sorted((c.pose.position.x, c.pose.position.y) for c in entity.cylinders) == \
        pytest.approx(sorted(tuple(c.center) for c in world.cylinders))

    path = messages(seen, t("trajectory"))[-1].entities[0]
    points = [(p.x, p.y) for p in path.lines[0].points]
    assert len(points) >= 3 and all(-0.5 - 1e-9 <= x <= 0.45 + 1e-9 and y == pytest.approx(-0.25) for x, y in points)

    assert messages(seen, topics.TRIAL_EVENTS) == [TRIAL]
    states = messages(seen, t("trial_state"))
    latest = states[-1]
    assert latest["trial"] == TRIAL and latest["goal"] == list(GOAL)
    assert latest["agent"]["state"] == "driving" and latest["tracker"]["state"] == "tracking"
    x, y = latest["pose"]["x"], latest["pose"]["y"]
    assert latest["pose"]["source"] == "tracker" and y == pytest.approx(-0.25)
    assert latest["distance_to_goal"] == pytest.approx(math.hypot(GOAL[0] - x, GOAL[1] - y))


def test_foxglove_follows_only_the_given_namespaces(zenoh_ports, publisher, page, origin):
    port = free_port()
    node = start_node("--port", str(port), "--namespace", NS, "--pose", "odom")
    try:
        publisher.session.put(keys.goal_pose(NS), b"\x00\x01garbage")  # malformed: counted and logged, never served
        threading.Thread(target=publisher.odometry, args=(NS, (0.4, 0.6, 1.0)), daemon=True).start()
        threading.Thread(target=publisher.poses, args=("tb3_2",), daemon=True).start()
        seen = watch(page, origin, port, [topics.TF, topics.robot_topic(NS, "odom")], min_s=1.0, max_s=30.0)
    finally:
        node.stop()
    assert seen["why"] == "all", f"{seen['why']}: {seen['counts']}\n{node.output()}"
    # Advertised from the start for a given namespace (no world given: no world channel); nothing of tb3_2.
    assert {c["topic"] for c in seen["channels"]} == {topics.TF, topics.TRIAL_EVENTS} | {
        topics.robot_topic(NS, name) for name in ROBOT}
    transforms = [tf for m in messages(seen, topics.TF) for tf in m.transforms]
    assert transforms and all(tf.child_frame_id == f"{NS}/base_link" for tf in transforms)  # --pose odom
    assert (transforms[0].translation.x, transforms[0].translation.y) == pytest.approx((0.4, 0.6))
    assert "malformed payload on tb3_1/goal_pose" in node.output()
    assert node.proc.returncode == 0, node.output()


def test_foxglove_draws_the_world_of_each_trials_session(zenoh_ports, stack, publisher, page, origin, tmp_path):
    service = stack.service(tmp_path / "service", "--no-runner")  # the real service: sessions and worlds over HTTP
    session = service.api.post("/api/sessions", json={"name": "fox", "world": "stage2", "algorithm": "ddqn"})
    assert session.status_code == 201, session.text
    port = free_port()
    node = start_node("--port", str(port), "--namespace", NS, "--world", "stage1", "--service", service.url)
    try:
        publisher.put_json(keys.trial_events(), TRIAL | {"session_id": session.json()["id"]})
        seen = watch(page, origin, port, [topics.WORLD], min_s=3.0, max_s=30.0)
    finally:
        node.stop()
    assert seen["why"] == "all", f"{seen['why']}: {seen['counts']}\n{node.output()}"
    (entity,) = messages(seen, topics.WORLD)[-1].entities  # stage1 (no cylinders) replaced by the session's stage2
    stage2 = load_world("stage2")
    assert entity.id == "world" and len(entity.cubes) == len(stage2.walls)
    assert len(entity.cylinders) == len(stage2.cylinders) > 0, node.output()


def test_foxglove_refuses_a_port_in_use(zenoh_ports):
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        node = Process([PYTHON, "-m", "arena.cli", "foxglove", "--port", str(port)])
        node.proc.wait(timeout=90)
        node.stop()
    assert node.proc.returncode == 2
    assert f"arena foxglove: error: cannot serve Foxglove on 127.0.0.1:{port}" in node.output()


def test_the_shipped_layout_shows_what_the_node_serves():
    shipped = REPO / "deploy" / "foxglove" / "arena-layout.json"
    assert shipped.read_text() == layout_json([NS]), "regenerate: arena foxglove --write-layout " + str(shipped)
    served = {topics.robot_topic(NS, name) for name in ROBOT} | set(SHARED)

    def named(value) -> set[str]:  # every topic the layout names, as a key (3D panel) or in a path (plot)
        if isinstance(value, dict):
            return set().union(*(named(k) | named(v) for k, v in value.items()))
        if isinstance(value, list):
            return set().union(*(named(v) for v in value))
        return {value.split(".")[0]} if isinstance(value, str) and value.startswith("/") else set()

    topics_named = named(json.loads(shipped.read_text()))
    replayed = {topics.robot_topic(NS, topics.REPLAY_TRAJECTORY)}  # what a trial's MCAP export holds besides
    assert {"/camera/image_raw/compressed", topics.WORLD, f"/{NS}/scan", f"/{NS}/trial_state"} <= topics_named
    assert topics_named <= served | replayed, topics_named - served - replayed
