"""Ground truth from a recording's pose topic, for ``arena track --truth-topic``.

A ``nav_msgs/Odometry`` (``odom``, the simulator's ``sim/truth``) or ``geometry_msgs/PoseStamped`` topic (a
motion-capture pose, a trial export's ``trajectory/...``) is read in full and interpolated at each tracked
frame's time (the header stamps on both sides: the clocks that stamped the capture and the pose), position
linearly and yaw along the shorter arc. A frame with no truth pose within :data:`MAX_GAP_S` either side is
not scored. The pose is taken in the world frame as it is: wheel odometry starts at the robot's start pose
and drifts, so scoring against ``odom`` measures tracker error plus odometry drift.

Which robot a topic is for: ``NS=TOPIC`` says it; else the robot whose namespace begins the topic
(``/tb3_1/odom``); else, with one robot tracked, that one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from tracker.pose_files import TruthRow
from tracker.source_rosbag import Recording
from tracker.sources import SourceError
from wire.codecs import ODOMETRY, POSE_STAMPED, DecodeError, decode_odom, decode_pose_stamped

TRUTH_TYPES = (ODOMETRY, POSE_STAMPED)
MAX_GAP_S = 0.2  # a frame further than this from the nearest truth pose on either side has no truth


@dataclass(frozen=True, eq=False)
class TruthTrack:
    robot: str  # namespace of the tracked robot
    topic: str
    msgtype: str
    t: np.ndarray  # (N,) seconds, increasing
    pose: np.ndarray  # (N, 3) x, y, yaw (yaw unwrapped)
    malformed: int

    def rows(self, frames: dict[int, float]) -> list[TruthRow]:
        """A truth row per frame (index -> time) that lies within the track, interpolated."""
        out = []
        for index, t in sorted(frames.items()):
            k = int(np.searchsorted(self.t, t))
            if k == len(self.t) or (self.t[k] != t and (k == 0 or t - self.t[k - 1] > MAX_GAP_S
                                                        or self.t[k] - t > MAX_GAP_S)):
                continue
            x, y, yaw = (float(np.interp(t, self.t, self.pose[:, i])) for i in range(3))
            out.append(TruthRow(index, t, self.robot, x, y, math.remainder(yaw, math.tau)))
        return out


def parse(specs: list[str], robots: list[str]) -> list[tuple[str, str]]:
    """(robot, topic) of each ``--truth-topic [NS=]TOPIC``."""
    out = []
    for spec in specs:
        robot, sep, topic = spec.partition("=")
        if not sep:
            robot, topic = _owner(spec, robots), spec
        elif robot not in robots:
            raise ValueError(f"--truth-topic {spec}: {robot} is not a tracked robot ({', '.join(robots)})")
        out.append((robot, topic))
    return out


def _owner(topic: str, robots: list[str]) -> str:
    first = topic.strip("/").split("/")[0]
    if first in robots:
        return first
    if len(robots) == 1:
        return robots[0]
    raise ValueError(f"--truth-topic {topic}: which robot is it for? write NS={topic} (robots: {', '.join(robots)})")


def read_track(spec: str, robot: str, topic: str) -> TruthTrack:
    """The poses of ``topic`` in the recording ``spec``, ordered by stamp; refuses a topic with none."""
    with Recording(spec) as recording:
        topic = recording.resolve(topic, TRUTH_TYPES, "pose", "--truth-topic")
        stamped, malformed, msgtype = [], 0, ""
        for msgtype, _, payload in recording.messages(topic, TRUTH_TYPES):
            try:
                p = decode_odom(payload) if msgtype == ODOMETRY else decode_pose_stamped(payload)
            except DecodeError:
                malformed += 1
                continue
            stamped.append((p.t, p.x, p.y, p.yaw))
    if not stamped:
        raise SourceError(f"{spec}: topic {topic} holds no decodable pose ({malformed} malformed)")
    data = np.array(sorted(stamped))
    data = data[np.concatenate([[True], np.diff(data[:, 0]) > 0])]  # one pose per stamp
    data[:, 3] = np.unwrap(data[:, 3])
    return TruthTrack(robot, topic, msgtype, data[:, 0], data[:, 1:], malformed)
