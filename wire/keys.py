"""Every Zenoh key expression the system uses, in one place.

ROS 2 topics follow the zenoh-bridge-ros2dds scheme: the topic name without its leading slash, prefixed by
the robot namespace when there is one (``/tb3_1/cmd_vel`` -> ``tb3_1/cmd_vel``; ``/cmd_vel`` -> ``cmd_vel``).
The project's own JSON messages live under the ``arena/`` root.
"""

from __future__ import annotations

import re

ROOT = "arena"
_NAMESPACE = re.compile(r"^[A-Za-z][A-Za-z0-9_]*(/[A-Za-z][A-Za-z0-9_]*)*$")

# ROS 2 topic -> message type carried on it.
ROS_TYPES = {
    "cmd_vel": "geometry_msgs/msg/Twist",
    "scan": "sensor_msgs/msg/LaserScan",
    "odom": "nav_msgs/msg/Odometry",
    "goal_pose": "geometry_msgs/msg/PoseStamped",
    "tracked_pose": "geometry_msgs/msg/PoseStamped",
    "camera/image_raw/compressed": "sensor_msgs/msg/CompressedImage",
    "battery_state": "sensor_msgs/msg/BatteryState",
}


def check_namespace(namespace: str) -> str:
    """A ROS namespace without slashes at the ends ('' for none); raises ValueError for anything else."""
    ns = namespace.strip("/")
    if ns and not _NAMESPACE.match(ns):
        raise ValueError(f"invalid robot namespace {namespace!r}: expected letters, digits and '_' (e.g. tb3_1)")
    return ns


def topic(name: str, namespace: str = "") -> str:
    """Key of a ROS 2 topic as zenoh-bridge-ros2dds maps it."""
    ns = check_namespace(namespace)
    return f"{ns}/{name}" if ns else name


def cmd_vel(ns: str = "") -> str:
    return topic("cmd_vel", ns)


def scan(ns: str = "") -> str:
    return topic("scan", ns)


def odom(ns: str = "") -> str:
    return topic("odom", ns)


def goal_pose(ns: str = "") -> str:
    return topic("goal_pose", ns)


def tracked_pose(ns: str = "") -> str:
    """The overhead tracker's pose of a robot (geometry_msgs/PoseStamped, stamp = capture time)."""
    return topic("tracked_pose", ns)


def battery_state(ns: str = "") -> str:
    """The robot's battery (sensor_msgs/BatteryState; ``turtlebot3_node`` publishes it as ``battery_state``)."""
    return topic("battery_state", ns)


def camera_image(camera: str = "") -> str:
    """Overhead camera frames (sensor_msgs/CompressedImage, JPEG)."""
    return topic("camera/image_raw/compressed", camera)


def _own(ns: str, *parts: str) -> str:
    ns = check_namespace(ns) or "_"  # '_' stands for "no namespace" under the arena root
    return "/".join((ROOT, ns, *parts))


def agent_status(ns: str = "") -> str:
    return _own(ns, "agent", "status")


def agent_decision(ns: str = "") -> str:
    """JSON, one per ``cmd_vel`` the live agent sends, right after it: what it sent (``linear``, ``angular``,
    ``state``, ``reason``), why it decided then (``trigger``: scan, watchdog, control, select, return, pose,
    tracker lost, stall, shutdown), the stamps of the pose and the scan it decided on (``pose_stamp``, ``scan_stamp``; null
    when it held none), when it sent it (``t``, epoch seconds) and ``latency_ms`` (from its trigger's arrival to the send; null
    for the shutdown's zero Twist). On one host every process reads the same CLOCK_REALTIME, so ``t - pose_stamp`` is the age of
    the pose the robot is driven on."""
    return _own(ns, "agent", "decision")


def agent_alive(ns: str = "") -> str:
    """Liveliness token of a robot's live agent."""
    return _own(ns, "agent", "alive")


def agent_control(ns: str = "") -> str:
    """JSON commands to a robot's live agent: {"command": "stop"} makes it publish a zero Twist and hold until
    the next goal. The evaluation service stops a robot this way, so that only the agent ever publishes
    ``cmd_vel`` (which access control can then enforce)."""
    return _own(ns, "agent", "control")


def agent_select(ns: str = "") -> str:
    """Queryable of a robot's live agent: which of the models it holds drives from now on. Query JSON
    {"model": NAME} (its ``--model`` argument); reply {"ok": true, "model", "hash", "algorithm", "source"} once
    it switched (its goal dropped, as a stop drops it), or {"ok": false, "error", "models"}. The evaluation
    service asks before each trial of a session of several models and checks the reply."""
    return _own(ns, "agent", "select")


def tracker_alive(ns: str = "") -> str:
    """Liveliness token the overhead tracker holds for each robot it follows: when the tracker dies its
    token vanishes at once, so the agent stops without waiting for the pose to go stale."""
    return _own(ns, "tracker", "alive")


def robot_alive(ns: str = "") -> str:
    """Liveliness token of a (virtual) robot."""
    return _own(ns, "robot", "alive")


def tracker_status(ns: str = "") -> str:
    return _own(ns, "tracker", "status")


def sim_event(ns: str = "") -> str:
    """Virtual robot events (collision, reset) as JSON."""
    return _own(ns, "sim", "event")


def sim_truth(ns: str = "") -> str:
    """The virtual robot's ground-truth pose and velocity (nav_msgs/Odometry CDR, frame ``map``, every physics
    tick). Simulation only: the simulated camera renders from it; ``odom`` is the drifting wheel odometry."""
    return _own(ns, "sim", "truth")


def sim_reset(ns: str = "") -> str:
    """Queryable: reset the virtual robot to its spawn or to a pose given as JSON {"x","y","yaw"}."""
    return _own(ns, "sim", "reset")


def trial_events() -> str:
    """The evaluation service's trial lifecycle events as JSON."""
    return f"{ROOT}/eval/trial"


def namespace_of(key: str, topic_name: str) -> str:
    """Inverse of :func:`topic`: the namespace of a key carrying ``topic_name`` ('' for none)."""
    if key == topic_name:
        return ""
    suffix = "/" + topic_name
    if not key.endswith(suffix):
        raise ValueError(f"key {key!r} does not carry topic {topic_name!r}")
    return key[: -len(suffix)]


def _valid(ns: str) -> str | None:
    try:
        return check_namespace(ns)
    except ValueError:
        return None


def ros_namespace(key: str, topic_name: str) -> str | None:
    """The robot namespace of a ROS topic key (a wildcard subscriber's sample); None for a key of this
    project's own ``arena/`` root or one whose prefix is no valid namespace."""
    ns = namespace_of(key, topic_name)
    return None if ns == ROOT or ns.startswith(ROOT + "/") else _valid(ns)


def own_namespace(key: str, suffix: str) -> str | None:
    """The namespace in ``arena/NS/<suffix>`` ('_' stands for none); None if it is no valid namespace."""
    ns = key[len(ROOT) + 1: -len(suffix) - 1]
    return "" if ns == "_" else _valid(ns)
