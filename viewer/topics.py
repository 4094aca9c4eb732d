"""The Foxglove topics ``arena foxglove`` serves, in one place (the node and the shipped layout use them).

Robot topics carry the robot namespace as ROS does (``/tb3_1/scan``; ``/scan`` for none), so the names match
a trial's MCAP export (``/NS/scan``, ``/NS/goal_pose``) and one layout serves live data and replays. Frames:
``map`` (the world frame), ``NS/base_link`` per robot (its pose in ``map`` on ``/tf``).
"""

from __future__ import annotations

MAP = "map"
TF = "/tf"  # foxglove.FrameTransforms: map -> NS/base_link, from each decisive pose
WORLD = "/arena/world"  # foxglove.SceneUpdate: walls, cylinders and bounds of the world
TRIAL_EVENTS = "/arena/trial"  # JSON: the evaluation service's trial events as published on arena/eval/trial

# Per robot namespace: name -> Foxglove schema.
ROBOT_TOPICS = {
    "tracked_pose": "foxglove.PoseInFrame",
    "odom": "foxglove.PoseInFrame",
    "scan": "foxglove.LaserScan",
    "goal_pose": "foxglove.PoseInFrame",
    "trajectory": "foxglove.SceneUpdate",
    "trial_state": "arena.TrialState",  # JSON
}


# What a trial's MCAP export (evaluation/mcap_export.py) holds besides those names: the stored trajectory samples as
# geometry_msgs/PoseStamped in map, per pose source; the layout shows the decisive one's so a replay draws the path.
REPLAY_TRAJECTORY = "trajectory/tracker"


def robot_topic(ns: str, name: str) -> str:
    return f"/{ns}/{name}" if ns else f"/{name}"


def camera_topic(key: str) -> str:
    """A camera's topic: its Zenoh key as a ROS topic (``/camera/image_raw/compressed``)."""
    return "/" + key


def base_frame(ns: str) -> str:
    return f"{ns}/base_link" if ns else "base_link"
