"""ROS 2 messages in CDR (with the 4-byte encapsulation header), via rosbags' ROS 2 Humble typestore.

The helpers take and return plain Python values (floats in SI units, seconds for times), so the rest of
the project never touches rosbags' dataclasses. Every ``decode_*`` raises :class:`DecodeError` on a
payload that is not a valid message of that type, or one over its type's size cap (:mod:`wire.limits`),
which is refused before any decoding.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass
from functools import cache

import numpy as np
from rosbags.typesys import Stores, get_typestore

from wire.limits import MAX_BYTES, MAX_SCAN_BEAMS


class DecodeError(ValueError):
    """A payload that is not a valid CDR message of the expected type."""


@cache
def typestore(store: Stores = Stores.ROS2_HUMBLE):
    return get_typestore(store)


def _t(name: str):
    return typestore().types[name]


def encode(msg: object, typename: str) -> bytes:
    return bytes(typestore().serialize_cdr(msg, typename))


def decode(payload: bytes | bytearray | memoryview, typename: str) -> object:
    """Decode a CDR payload; any malformation, or a size over the type's cap, becomes a DecodeError with the
    reason."""
    cap = MAX_BYTES.get(typename)
    if cap is not None and len(payload) > cap:
        raise DecodeError(f"{typename}: payload of {len(payload)} bytes is over the cap of {cap}")
    data = bytes(payload)
    if len(data) < 4 or data[0] != 0 or data[1] not in (0, 1):
        raise DecodeError(f"{typename}: missing or bad CDR encapsulation header")
    try:
        msg = typestore().deserialize_cdr(data, typename)
        canonical = len(typestore().serialize_cdr(msg, typename))
    except Exception as exc:  # rosbags raises assorted errors (struct, index, value) on garbage
        raise DecodeError(f"{typename}: {type(exc).__name__}: {exc}") from None
    # rosbags' own bounds checks are asserts (gone under python -O): a message of another type can then
    # decode "successfully". Its size never matches, so check it here; up to 3 bytes of end padding are fine.
    if not 0 <= len(data) - canonical <= 3:
        raise DecodeError(f"{typename}: payload of {len(data)} bytes does not match the type ({canonical} bytes)")
    return msg


# --- small pieces -----------------------------------------------------------------------------------


def stamp(t: float):
    sec = math.floor(t)
    nanosec = min(int(round((t - sec) * 1e9)), 999_999_999)
    return _t("builtin_interfaces/msg/Time")(sec=int(sec), nanosec=nanosec)


def seconds(ts) -> float:
    """A builtin_interfaces/Time in seconds, correctly rounded (the integer nanoseconds divided exactly: sec +
    nanosec * 1e-9 rounds up to three times, so a stamp of 1.38 s came back 1 ulp off the 69 / 50 a frame
    index / fps gives)."""
    return (int(ts.sec) * 1_000_000_000 + int(ts.nanosec)) / 1_000_000_000


def header_stamp(payload: bytes | bytearray | memoryview) -> float:
    """The header stamp of a stamped message (one whose first field is a ``std_msgs/Header``: CompressedImage,
    LaserScan, PoseStamped, ...) from its first 12 bytes, without decoding the rest: all that thinning a
    camera stream needs of each frame."""
    head = bytes(payload[:12])
    if len(head) < 12 or head[0] != 0 or head[1] not in (0, 1):
        raise DecodeError("missing or bad CDR encapsulation header, or too short for a header stamp")
    sec, nanosec = struct.unpack("<iI" if head[1] == 1 else ">iI", head[4:12])
    if nanosec > 999_999_999:
        raise DecodeError(f"header stamp with {nanosec} nanoseconds")
    return sec + nanosec * 1e-9


def header(t: float, frame_id: str):
    return _t("std_msgs/msg/Header")(stamp=stamp(t), frame_id=frame_id)


def quaternion_from_yaw(yaw: float):
    return _t("geometry_msgs/msg/Quaternion")(x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2))


def yaw_from_quaternion(q) -> float:
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def _vec3(x=0.0, y=0.0, z=0.0):
    return _t("geometry_msgs/msg/Vector3")(x=float(x), y=float(y), z=float(z))


def _pose(x: float, y: float, yaw: float):
    point = _t("geometry_msgs/msg/Point")(x=float(x), y=float(y), z=0.0)
    return _t("geometry_msgs/msg/Pose")(position=point, orientation=quaternion_from_yaw(yaw))


def _finite(*values: float) -> None:
    if not all(math.isfinite(v) for v in values):
        raise DecodeError(f"non-finite value in {values}")


# --- geometry_msgs/Twist (cmd_vel) ------------------------------------------------------------------

TWIST = "geometry_msgs/msg/Twist"


def encode_twist(linear_x: float, angular_z: float) -> bytes:
    return encode(_t(TWIST)(linear=_vec3(linear_x), angular=_vec3(z=angular_z)), TWIST)


def decode_twist(payload: bytes) -> tuple[float, float]:
    """(linear.x, angular.z) of a Twist; other components are ignored, as a diff-drive base does."""
    msg = decode(payload, TWIST)
    v, w = float(msg.linear.x), float(msg.angular.z)
    _finite(v, w)
    return v, w


# --- geometry_msgs/PoseStamped (goal_pose, tracked_pose) --------------------------------------------

POSE_STAMPED = "geometry_msgs/msg/PoseStamped"


@dataclass(frozen=True)
class Pose2DStamped:
    x: float
    y: float
    yaw: float
    t: float
    frame_id: str = "map"


def encode_pose_stamped(x: float, y: float, yaw: float, t: float, frame_id: str = "map") -> bytes:
    return encode(_t(POSE_STAMPED)(header=header(t, frame_id), pose=_pose(x, y, yaw)), POSE_STAMPED)


def decode_pose_stamped(payload: bytes) -> Pose2DStamped:
    msg = decode(payload, POSE_STAMPED)
    p = msg.pose.position
    out = Pose2DStamped(float(p.x), float(p.y), yaw_from_quaternion(msg.pose.orientation), seconds(msg.header.stamp),
                        msg.header.frame_id)
    _finite(out.x, out.y, out.yaw)
    return out


# --- nav_msgs/Odometry (odom) -----------------------------------------------------------------------

ODOMETRY = "nav_msgs/msg/Odometry"


@dataclass(frozen=True)
class Odom2D:
    x: float
    y: float
    yaw: float
    v: float
    w: float
    t: float


def encode_odom(x: float, y: float, yaw: float, v: float, w: float, t: float, frame_id: str = "odom",
                child_frame_id: str = "base_footprint") -> bytes:
    cov = np.zeros(36, dtype=np.float64)
    pose = _t("geometry_msgs/msg/PoseWithCovariance")(pose=_pose(x, y, yaw), covariance=cov)
    twist = _t("geometry_msgs/msg/TwistWithCovariance")(
        twist=_t(TWIST)(linear=_vec3(v), angular=_vec3(z=w)), covariance=cov.copy()
    )
    msg = _t(ODOMETRY)(header=header(t, frame_id), child_frame_id=child_frame_id, pose=pose, twist=twist)
    return encode(msg, ODOMETRY)


def decode_odom(payload: bytes) -> Odom2D:
    msg = decode(payload, ODOMETRY)
    p = msg.pose.pose
    out = Odom2D(float(p.position.x), float(p.position.y), yaw_from_quaternion(p.orientation),
                 float(msg.twist.twist.linear.x), float(msg.twist.twist.angular.z), seconds(msg.header.stamp))
    _finite(out.x, out.y, out.yaw, out.v, out.w)
    return out


# --- sensor_msgs/LaserScan (scan) -------------------------------------------------------------------

LASER_SCAN = "sensor_msgs/msg/LaserScan"


@dataclass(frozen=True)
class Scan:
    ranges: np.ndarray  # float32, metres; beam i at angle_min + i * angle_increment
    angle_min: float
    angle_increment: float
    range_min: float
    range_max: float
    t: float


def encode_scan(ranges: np.ndarray, t: float, *, angle_min: float = 0.0, angle_increment: float | None = None,
                range_min: float = 0.12, range_max: float = 3.5, scan_time: float = 0.2, frame_id: str = "base_scan") -> bytes:
    ranges = np.asarray(ranges, dtype=np.float32)
    inc = (2 * math.pi / len(ranges)) if angle_increment is None else angle_increment
    msg = _t(LASER_SCAN)(
        header=header(t, frame_id), angle_min=angle_min, angle_max=angle_min + inc * (len(ranges) - 1),
        angle_increment=inc, time_increment=scan_time / len(ranges), scan_time=scan_time,
        range_min=range_min, range_max=range_max, ranges=ranges, intensities=np.zeros(0, dtype=np.float32),
    )
    return encode(msg, LASER_SCAN)


def decode_scan(payload: bytes) -> Scan:
    msg = decode(payload, LASER_SCAN)
    if len(msg.ranges) == 0:
        raise DecodeError(f"{LASER_SCAN}: no ranges")
    if len(msg.ranges) > MAX_SCAN_BEAMS:
        raise DecodeError(f"{LASER_SCAN}: {len(msg.ranges)} ranges, over the cap of {MAX_SCAN_BEAMS}")
    _finite(msg.angle_min, msg.angle_increment)
    return Scan(np.asarray(msg.ranges, dtype=np.float32), float(msg.angle_min), float(msg.angle_increment),
                float(msg.range_min), float(msg.range_max), seconds(msg.header.stamp))


# --- sensor_msgs/CompressedImage (camera) -----------------------------------------------------------

COMPRESSED_IMAGE = "sensor_msgs/msg/CompressedImage"


def encode_compressed_image(data: bytes, t: float, fmt: str = "jpeg", frame_id: str = "camera") -> bytes:
    msg = _t(COMPRESSED_IMAGE)(header=header(t, frame_id), format=fmt, data=np.frombuffer(data, dtype=np.uint8))
    return encode(msg, COMPRESSED_IMAGE)


def decode_compressed_image(payload: bytes) -> tuple[bytes, float, str]:
    """(image bytes, capture time, format)."""
    msg = decode(payload, COMPRESSED_IMAGE)
    return bytes(msg.data), seconds(msg.header.stamp), msg.format


# --- sensor_msgs/Image (raw camera frames in recordings) --------------------------------------------

IMAGE = "sensor_msgs/msg/Image"


@dataclass(frozen=True, eq=False)
class RawImage:
    height: int
    width: int
    encoding: str  # rgb8, bgr8, mono8, bayer_rggb8, 16UC1, ... (sensor_msgs/image_encodings.hpp)
    is_bigendian: bool
    step: int  # bytes per row, padding included
    data: np.ndarray  # uint8, step * height bytes (or more)
    t: float


def decode_image(payload: bytes) -> RawImage:
    """The fields of a raw Image; turning its bytes into pixels is the reader's business (the encoding)."""
    msg = decode(payload, IMAGE)
    return RawImage(int(msg.height), int(msg.width), str(msg.encoding), bool(msg.is_bigendian), int(msg.step),
                    np.asarray(msg.data, dtype=np.uint8), seconds(msg.header.stamp))


# --- sensor_msgs/BatteryState (battery_state) -------------------------------------------------------

BATTERY_STATE = "sensor_msgs/msg/BatteryState"
LIPO = 3  # BatteryState.POWER_SUPPLY_TECHNOLOGY_LIPO: the Burger's 3S pack


@dataclass(frozen=True)
class Battery:
    voltage: float  # V
    percentage: float | None  # 0..1; None: not measured (ROS: NaN)
    current: float | None  # A, negative while discharging; None: not measured
    t: float


def encode_battery(voltage: float, t: float, *, percentage: float = math.nan, current: float = math.nan,
                   cells: tuple[float, ...] = (), design_capacity: float = math.nan, frame_id: str = "") -> bytes:
    """A BatteryState as ``turtlebot3_node`` fills it: voltage (and what else is measured; NaN where not),
    discharging, a present Li-Po."""
    msg = _t(BATTERY_STATE)(
        header=header(t, frame_id), voltage=float(voltage), temperature=math.nan, current=float(current),
        charge=math.nan, capacity=math.nan, design_capacity=float(design_capacity), percentage=float(percentage),
        power_supply_status=2, power_supply_health=0, power_supply_technology=LIPO, present=True,
        cell_voltage=np.asarray(cells, dtype=np.float32), cell_temperature=np.zeros(0, dtype=np.float32),
        location="", serial_number="")
    return encode(msg, BATTERY_STATE)


def _measured(value: float) -> float | None:
    return float(value) if math.isfinite(value) else None


def decode_battery(payload: bytes) -> Battery:
    """The voltage (finite, >= 0: a battery that reads none is no reading) with percentage and current where
    measured; NaN fields (unmeasured, as REP/BatteryState says) become None."""
    msg = decode(payload, BATTERY_STATE)
    voltage = float(msg.voltage)
    if not (math.isfinite(voltage) and voltage >= 0):
        raise DecodeError(f"{BATTERY_STATE}: voltage {voltage} is not a reading")
    return Battery(voltage, _measured(msg.percentage), _measured(msg.current), seconds(msg.header.stamp))
