"""A trial's MCAP export holds ROS 2 messages Foxglove can decode: ros2msg schemas, CDR payloads."""

from __future__ import annotations

import io
from datetime import UTC, datetime

import numpy as np
import pytest
from fastapi.testclient import TestClient
from mcap.reader import make_reader
from rosbags.typesys import get_types_from_msg

from evaluation.app import app_factory
from evaluation.schemas import Message, Plan, Point, Pose, Sample, SessionCreate, Slot
from evaluation.settings import Settings
from wire.codecs import decode_pose_stamped, decode_scan, decode_twist, encode_scan, encode_twist, typestore


@pytest.fixture
def recorded(store, token, tmp_path):
    """A finished trial of robot tb3_1 with poses from two sources and a logged scan and cmd_vel."""
    session = store.create_session(SessionCreate(name="s", world="stage2", algorithm="ddqn", robot_namespace="tb3_1"),
                                   Plan(goals=[Point(x=1.5, y=-1.5)], trials_per_goal=1))
    trial = store.create_trial(session.id, Slot(goal_index=0, repetition=0), Pose(x=0, y=0),
                               started_at=datetime.fromtimestamp(1000.0, UTC))
    store.append_samples(trial.id, [Sample(1000.0 + 0.1 * i, 0.1 * i, -0.1 * i, -0.78, "tracker") for i in range(10)])
    store.append_samples(trial.id, [Sample(1000.05, 0.0, 0.0, 0.0, "odom")])
    ranges = np.linspace(0.2, 3.5, 360, dtype=np.float32)
    store.append_messages(trial.id, [Message(1000.2, "scan", "sensor_msgs/msg/LaserScan", encode_scan(ranges, 1000.2)),
                                     Message(1000.3, "cmd_vel", "geometry_msgs/msg/Twist", encode_twist(0.15, 0.75))])
    store.finish_trial(trial.id, "success")
    app = app_factory(Settings(data_dir=tmp_path, token=token, static_dir=None), store=store)
    with TestClient(app, client=("127.0.0.1", 1)) as c:
        body = c.get(f"/api/trials/{trial.id}/export.mcap")
    assert body.status_code == 200 and f"trial-{trial.id}.mcap" in body.headers["content-disposition"]
    yield make_reader(io.BytesIO(body.content)), ranges


def test_mcap_has_ros2_schemas_with_full_definitions(recorded):
    reader, _ = recorded
    summary = reader.get_summary()
    assert reader.get_header().profile == "ros2"
    for schema in summary.schemas.values():
        assert schema.encoding == "ros2msg"
        parsed = get_types_from_msg(schema.data.decode(), schema.name)  # definition and its dependencies
        assert schema.name in parsed and all(dep in typestore().types for dep in parsed)
    assert {c.message_encoding for c in summary.channels.values()} == {"cdr"}
    assert {c.topic for c in summary.channels.values()} == {
        "/tb3_1/trajectory/tracker", "/tb3_1/trajectory/odom", "/tb3_1/scan", "/tb3_1/cmd_vel", "/tb3_1/goal_pose"}


def test_mcap_messages_decode_to_what_was_recorded(recorded):
    reader, ranges = recorded
    by_topic: dict[str, list] = {}
    times = []
    for schema, channel, message in reader.iter_messages(log_time_order=False):
        by_topic.setdefault(channel.topic, []).append((schema.name, message))
        times.append(message.log_time)
    assert times == sorted(times)  # written in time order
    poses = [decode_pose_stamped(m.data) for _, m in by_topic["/tb3_1/trajectory/tracker"]]
    assert [p.x for p in poses] == pytest.approx([0.1 * i for i in range(10)])
    assert poses[3].yaw == pytest.approx(-0.78) and poses[3].t == pytest.approx(1000.3) and poses[3].frame_id == "map"
    (name, scan), = by_topic["/tb3_1/scan"]
    assert name == "sensor_msgs/msg/LaserScan" and np.array_equal(decode_scan(scan.data).ranges, ranges)
    assert decode_twist(by_topic["/tb3_1/cmd_vel"][0][1].data) == pytest.approx((0.15, 0.75))
    (_, goal), = by_topic["/tb3_1/goal_pose"]  # synthesised from the trial: the runner logged none
    g = decode_pose_stamped(goal.data)
    assert (g.x, g.y, g.t) == pytest.approx((1.5, -1.5, 1000.0)) and goal.log_time == 1000 * 10**9


def test_mcap_metadata_names_the_session_and_trial(recorded):
    reader, _ = recorded
    (meta,) = list(reader.iter_metadata())
    assert meta.name == "arena.trial"
    assert meta.metadata["session.algorithm"] == "ddqn" and meta.metadata["trial.outcome"] == "success"
