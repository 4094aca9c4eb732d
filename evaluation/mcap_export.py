"""One trial as an MCAP file that Foxglove opens: ROS 2 messages (schema encoding ``ros2msg`` with the
full message definitions, message encoding ``cdr``).

Topics (``/NS`` is the robot namespace, empty for none):

- ``/NS/trajectory/<source>`` geometry_msgs/PoseStamped in frame ``map``: the stored trajectory samples.
- ``/NS/<topic>`` for every message the runner logged (scan, cmd_vel, goal_pose, the overhead camera's thinned
  frames on ``/NS/camera/image_raw/compressed`` as sensor_msgs/CompressedImage: Foxglove shows them as video), bytes
  as received, at their stored times (a camera frame's: its capture stamp).
- ``/NS/goal_pose`` is synthesised at the trial's start from the trial's goal if the runner logged none.

A metadata record ``arena.trial`` carries the session and trial fields.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from typing import BinaryIO

from mcap.writer import Writer

from domain import __version__
from evaluation.schemas import Message, SampleOut, SessionOut, TrialOut
from wire.codecs import POSE_STAMPED, encode_pose_stamped, typestore

FRAME = "map"


def schema_text(msgtype: str) -> str:
    """The ``.msg`` definition with its dependencies, in the layout ros2msg schemas use."""
    return typestore().generate_msgdef(msgtype, ros_version=2)[0]


def _ns_prefix(namespace: str) -> str:
    return f"/{namespace.strip('/')}" if namespace.strip("/") else ""


def trial_records(session: SessionOut, trial: TrialOut, samples: Sequence[SampleOut],
                  messages: Sequence[Message]) -> list[Message]:
    """Everything the file will hold, as (t, full topic, type, CDR) sorted by time."""
    ns = _ns_prefix(session.robot_namespace)
    records = [Message(s.t, f"{ns}/trajectory/{re.sub(r'[^A-Za-z0-9_]', '_', s.source)}", POSE_STAMPED,
                       encode_pose_stamped(s.x, s.y, s.yaw, s.t, FRAME)) for s in samples]
    records += [Message(m.t, f"{ns}/{m.topic}", m.msgtype, m.data) for m in messages]
    if not any(m.topic == "goal_pose" for m in messages):
        t0 = trial.started_at.timestamp()
        goal = encode_pose_stamped(trial.goal.x, trial.goal.y, 0.0, t0, FRAME)
        records.append(Message(t0, f"{ns}/goal_pose", POSE_STAMPED, goal))
    return sorted(records, key=lambda m: m.t)


def _metadata(session: SessionOut, trial: TrialOut) -> dict[str, str]:
    fields = {f"session.{k}": v for k, v in session.model_dump(mode="json", exclude={"plan", "next_slot"}).items()}
    fields |= {f"trial.{k}": v for k, v in trial.model_dump(mode="json").items()}
    return {k: "" if v is None else str(v) for k, v in fields.items()}


def write_trial_mcap(out: BinaryIO, session: SessionOut, trial: TrialOut, samples: Sequence[SampleOut],
                     messages: Sequence[Message]) -> None:
    writer = Writer(out)
    writer.start(profile="ros2", library=f"arena {__version__}")
    schemas: dict[str, int] = {}
    channels: dict[tuple[str, str], int] = {}  # one channel per topic and type
    sequence: dict[int, int] = {}
    for m in trial_records(session, trial, samples, messages):
        if m.msgtype not in schemas:
            schemas[m.msgtype] = writer.register_schema(m.msgtype, "ros2msg", schema_text(m.msgtype).encode())
        key = (m.topic, m.msgtype)
        if key not in channels:
            channels[key] = writer.register_channel(m.topic, "cdr", schemas[m.msgtype])
        channel = channels[key]
        sequence[channel] = sequence.get(channel, 0) + 1
        stamp = max(0, round(m.t * 1e9))
        writer.add_message(channel, log_time=stamp, data=m.data, publish_time=stamp, sequence=sequence[channel])
    writer.add_metadata("arena.trial", _metadata(session, trial))
    writer.finish()
