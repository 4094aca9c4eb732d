"""How much any message may carry: the size caps per message type.

Every subscriber (:func:`wire.subscriber.subscribe`) refuses a payload over its key's cap before decoding it, and
:func:`wire.codecs.decode` refuses one over its type's cap, so a 40 MB "scan" is neither decoded nor stored.
The caps are the largest message a real sender could plausibly need, with room to spare:

* ``geometry_msgs/Twist``: 52 bytes, fixed.
* ``PoseStamped``, ``Odometry``: fixed but for the header's frame ids, allowed :data:`MAX_FRAME_ID` bytes each
  (ROS frame names are a few characters: ``map``, ``odom``, ``base_footprint``).
* ``LaserScan``: :data:`MAX_SCAN_BEAMS` ranges and as many intensities. The Burger's LDS-01 has 360 beams;
  Hokuyo UTM-30LX/UST-20LX and SICK LMS1xx publish 1081, an RPLIDAR S2/S3 about 3,200 per turn at 10 Hz,
  pointcloud_to_laserscan from a 2,048-column lidar 2,048; 8,192 covers these with room (66 KB).
* ``BatteryState``: fixed but for the header's frame id, :data:`MAX_BATTERY_CELLS` cell voltages and as many cell
  temperatures (the Burger's pack has 3 cells; a 16S pack 16), and ``location`` and ``serial_number`` of
  :data:`MAX_BATTERY_TEXT` bytes each.
* ``CompressedImage``: :data:`MAX_IMAGE_BYTES` of image data (a 1280x720 JPEG of the arena is ~100-300 KB;
  4K at high quality a few MB).
* the project's JSON (statuses, events, commands under ``arena/``): :data:`MAX_JSON_BYTES`, nested at most
  :data:`MAX_JSON_DEPTH` deep (they nest 3 deep; Python's json module and everything that walks a decoded value
  recurse, so a 900-deep document must never be decoded).

(How fast a twist on ``cmd_vel`` may drive the robot is the robot's business: :func:`domain.robot.clamp_twist`.)
"""

from __future__ import annotations

import re

import numpy as np

from wire.keys import ROOT, ROS_TYPES

MAX_FRAME_ID = 256  # bytes of a header's frame_id
MAX_SCAN_BEAMS = 8192  # ranges in one LaserScan
MAX_IMAGE_BYTES = 8 << 20  # bytes of one compressed camera frame
MAX_FORMAT = 32  # bytes of a CompressedImage's format ("jpeg", "rgb8; jpeg compressed bgr8")
MAX_BATTERY_CELLS = 64  # cell voltages (and cell temperatures) in one BatteryState
MAX_BATTERY_TEXT = 256  # bytes of a BatteryState's location and of its serial number
MAX_JSON_BYTES = 64 << 10  # bytes of one JSON status, event or command (the agent's status is ~0.5 KB)
MAX_JSON_DEPTH = 32  # nesting of JSON arrays and objects
DEFAULT_BYTES = 1 << 20  # a key of no known message type
_PAD = 3  # CDR end padding a sender may add (wire.codecs.decode allows it)

# CDR sizes (4-byte encapsulation header included) of the largest message of each type.
MAX_BYTES = {
    "geometry_msgs/msg/Twist": 52 + _PAD,
    "geometry_msgs/msg/PoseStamped": 76 + MAX_FRAME_ID + _PAD,
    "nav_msgs/msg/Odometry": 708 + 2 * MAX_FRAME_ID + _PAD,
    "sensor_msgs/msg/LaserScan": 56 + MAX_FRAME_ID + 2 * 4 * MAX_SCAN_BEAMS + _PAD,
    "sensor_msgs/msg/BatteryState": 73 + MAX_FRAME_ID + 2 * 4 * MAX_BATTERY_CELLS + 2 * MAX_BATTERY_TEXT + _PAD,
    "sensor_msgs/msg/CompressedImage": 32 + MAX_FRAME_ID + MAX_FORMAT + MAX_IMAGE_BYTES + _PAD,
}


def max_payload(key: str) -> int:
    """The cap in bytes for payloads on ``key`` (a key or the key expression a subscriber declares)."""
    if key == ROOT or key.startswith(ROOT + "/"):
        return MAX_BYTES["nav_msgs/msg/Odometry"] if key.endswith("/sim/truth") else MAX_JSON_BYTES
    for topic, typename in ROS_TYPES.items():
        if key == topic or key.endswith("/" + topic):
            return MAX_BYTES[typename]
    return DEFAULT_BYTES


_STRING = re.compile(rb'"(?:[^"\\]|\\.)*+"', re.DOTALL)  # a JSON string literal (escapes included)
_OPEN, _CLOSE = np.frombuffer(b"[{", np.uint8), np.frombuffer(b"]}", np.uint8)


def json_depth(data: bytes) -> int:
    """How deep arrays and objects nest in a JSON document, found without recursion (brackets inside strings
    do not count). For malformed text it errs high, never low, over what a parser would read before failing."""
    codes = np.frombuffer(_STRING.sub(b"", data), np.uint8)
    steps = np.isin(codes, _OPEN).astype(np.int64) - np.isin(codes, _CLOSE)
    return int(np.cumsum(steps).max(initial=0))

