"""The arena's live Zenoh traffic as Foxglove channels, in Foxglove's own schemas, so the Foxglove app opens it
with no configuration (``arena foxglove``; the topics are in :mod:`viewer.topics`).

A node of its own, not part of ``arena serve``: every part of arena is its own process over Zenoh, and this one
only listens (it publishes nothing on Zenoh, so on the secure network it is a ``viewer``). It can run on the
operator's laptop, be restarted, or be left out, without touching the service that judges trials; the service
stays as light as it is.

What it forwards: camera frames (``foxglove.CompressedImage``, thinned to ``camera_fps``), each robot's tracked
and odometry poses (``foxglove.PoseInFrame``) with the decisive one as the ``map -> NS/base_link`` transform,
its scan (``foxglove.LaserScan`` in ``NS/base_link``, no-returns as NaN, which Foxglove does not draw), its goal,
its trajectory since the trial began (``foxglove.SceneUpdate`` line strip, thinned), its trial state (JSON:
the latest trial event, agent and tracker status, the distance to the goal), the trial events, and the world
(``--world``, or each trial's session's world read from the evaluation service with ``--service``).
The camera, scans and odometry (unless ``--pose odom``) are decoded only while a Foxglove client subscribes to
them, so the node costs little while nobody watches; state that changes rarely (world, goal, trajectory, trial
state) is sent again to each new subscriber.
"""

from __future__ import annotations

import json
import logging
import math
import queue
import threading
import time
from dataclasses import dataclass, field
from typing import Any

import foxglove
import numpy as np
import zenoh
from foxglove.channels import (
    CompressedImageChannel,
    FrameTransformsChannel,
    LaserScanChannel,
    PoseInFrameChannel,
    SceneUpdateChannel,
)
from foxglove.messages import CompressedImage, FrameTransform, FrameTransforms, LaserScan, PoseInFrame, Timestamp, Vector3

from domain.json_safe import finite
from domain.scan import valid_returns
from domain.world import World
from viewer import topics
from viewer.scene import planar_pose, trajectory_scene, world_scene, yaw_quaternion
from viewer.worlds import SessionWorlds
from wire import codecs, keys
from wire.codecs import DecodeError
from wire.subscriber import MALFORMED, decode_json, subscribe, subscribe_namespaced

log = logging.getLogger(__name__)

ANY = "**"
MAX_ROBOTS = 32  # namespaces given channels; more (a made-up flood) are ignored, logged once
SCAN_MOUNT = (-0.032, 0.0, 0.172)  # m, base_scan in base_link on the TurtleBot3 Burger (URDF scan_joint)
PATH_STEP = 0.01  # m a robot moves before its trajectory gets a point
PATH_PERIOD = 0.5  # s between two trajectory updates of one robot
MAX_PATH_POINTS = 20_000  # beyond, the trajectory keeps every other point
STATE_PERIOD = 0.2  # s between two trial states of one robot (a trial event goes out at once)

TRIAL_STATE_SCHEMA = {
    "type": "object",
    "title": "arena.TrialState",
    "description": "One robot's trial as arena sees it live",
    "properties": {
        "namespace": {"type": "string"},
        "distance_to_goal": {"type": ["number", "null"], "description": "m, decisive pose to goal"},
        "pose": {"type": ["object", "null"], "description": "the decisive pose: x, y (m), yaw (rad), t (s), source"},
        "goal": {"type": ["array", "null"], "items": {"type": "number"}},
        "trial": {"type": ["object", "null"], "description": "the latest event on arena/eval/trial for this robot"},
        "agent": {"type": ["object", "null"], "description": "the live agent's status (arena/NS/agent/status)"},
        "tracker": {"type": ["object", "null"], "description": "the tracker's status (arena/NS/tracker/status)"},
    },
}
TRIAL_EVENTS_SCHEMA = {"type": "object", "title": "arena.TrialEvent",
                       "properties": {"type": {"type": "string"}, "ns": {"type": "string"},
                                      "trial_id": {"type": "integer"}, "state": {"type": "string"}}}


def json_channel(topic: str, schema: dict, context: foxglove.Context) -> foxglove.Channel:
    """A JSON channel with a named JSON Schema (Foxglove's plot and raw-message panels complete its fields)."""
    named = foxglove.Schema(name=schema["title"], encoding="jsonschema", data=json.dumps(schema).encode())
    return foxglove.Channel(topic, schema=named, message_encoding="json", context=context)


def stamp(t: float) -> Timestamp:
    return Timestamp.from_epoch_secs(max(t, 0.0))


def _json_object(payload: bytes) -> dict[str, Any]:
    value = decode_json(payload)
    if not isinstance(value, dict):
        raise DecodeError(f"expected a JSON object, got {type(value).__name__}")
    return value


def _decoded(key: str, decoder, payload: bytes):
    """``decoder(payload)``, or None for a malformed payload, counted as :mod:`wire.subscriber` counts them (for
    what is decoded only when a client watches it)."""
    try:
        return decoder(payload)
    except DecodeError as exc:
        MALFORMED.record(key, str(exc))
        return None


@dataclass
class Robot:
    """One robot's channels and what the node remembers of it."""

    ns: str
    channels: dict[str, Any]
    pose: tuple[float, float, float, float] | None = None  # decisive pose x, y, yaw, t
    goal: tuple[float, float] | None = None
    path: list[tuple[float, float]] = field(default_factory=list)
    path_changed: bool = False
    path_sent: float = -math.inf  # monotonic
    state_sent: float = -math.inf
    trial: dict | None = None
    agent: dict | None = None
    tracker: dict | None = None


class Bridge:
    """Subscribes the arena's keys on ``session`` and logs Foxglove messages on channels of ``context``
    (the WebSocket server's, which takes the bridge as its ``server_listener``). ``namespaces``: the robots to
    follow (None: every one seen)."""

    def __init__(self, session: zenoh.Session, context: foxglove.Context, namespaces: list[str] | None = None,
                 pose_source: str = "tracker", world: World | None = None, camera_fps: float = 10.0,
                 service: str | None = None, token: str | None = None) -> None:
        if pose_source not in ("tracker", "odom"):
            raise ValueError(f"pose source must be tracker or odom, got {pose_source!r}")
        if camera_fps < 0 or not math.isfinite(camera_fps):
            raise ValueError(f"--camera-fps must be 0 (every frame) or more, got {camera_fps}")
        self.session, self.context, self.pose_source, self.world = session, context, pose_source, world
        self.followed = None if namespaces is None else {keys.check_namespace(ns) for ns in namespaces}
        self.camera_period = 1.0 / camera_fps if camera_fps else 0.0
        self._lock = threading.Lock()
        self._robots: dict[str, Robot] = {}
        self._cameras: dict[str, list] = {}  # key -> [channel, monotonic time the next frame is due]
        self._latched: dict[str, tuple[Any, Any]] = {}  # topic -> (channel, last message) sent again on subscribe
        self._resend: queue.SimpleQueue[str | None] = queue.SimpleQueue()
        self._too_many_logged = False
        self.tf = FrameTransformsChannel(topics.TF, context=context)
        self.trial_events = json_channel(topics.TRIAL_EVENTS, TRIAL_EVENTS_SCHEMA, context)
        follows = service is not None
        self.world_channel = SceneUpdateChannel(topics.WORLD, context=context) if world or follows else None
        self.sessions = SessionWorlds(service, self.show_world, token) if follows else None
        for ns in sorted(self.followed or ()):
            self._robot(ns)
        self._entities: list = []
        self._worker = threading.Thread(target=self._resend_loop, name="foxglove-latch", daemon=True)

    # --- lifecycle ------------------------------------------------------------------------------------

    def start(self) -> None:
        if self.world is not None:
            self.show_world(self.world)
        self._worker.start()
        admits = self._admits
        ros = lambda topic: lambda key: keys.ros_namespace(key, topic)  # noqa: E731
        own = lambda suffix: lambda key: keys.own_namespace(key, suffix)  # noqa: E731
        root = keys.ROOT
        self._entities = [
            subscribe_namespaced(self.session, f"{ANY}/tracked_pose", ros("tracked_pose"), admits,
                                 codecs.decode_pose_stamped, lambda ns, p: self._on_pose(ns, "tracked_pose", p)),
            subscribe_namespaced(self.session, f"{ANY}/odom", ros("odom"), admits, bytes, self._on_odom),
            subscribe_namespaced(self.session, f"{ANY}/scan", ros("scan"), admits, bytes, self._on_scan),
            subscribe_namespaced(self.session, f"{ANY}/goal_pose", ros("goal_pose"), admits,
                                 codecs.decode_pose_stamped, self._on_goal),
            subscribe_namespaced(self.session, f"{root}/{ANY}/agent/status", own("agent/status"), admits,
                                 _json_object, lambda ns, s: self._on_status(ns, "agent", s)),
            subscribe_namespaced(self.session, f"{root}/{ANY}/tracker/status", own("tracker/status"), admits,
                                 _json_object, lambda ns, s: self._on_status(ns, "tracker", s)),
            subscribe(self.session, keys.trial_events(), _json_object, self._on_trial_event),
            subscribe(self.session, f"{ANY}/{keys.camera_image()}", bytes, self._on_camera),
        ]

    def close(self) -> None:
        for entity in self._entities:
            entity.undeclare()
        self._entities = []
        self._resend.put(None)
        if self.sessions is not None:
            self.sessions.close()

    def show_world(self, world: World) -> None:
        """Draw ``world`` (replacing the one drawn), now and for every client that subscribes later."""
        self.world = world
        self._latch(topics.WORLD, self.world_channel, world_scene(world, time.time()))

    # --- Foxglove server listener: a new subscriber gets the latched state --------------------------------

    def on_subscribe(self, client, channel) -> None:
        self._resend.put(channel.topic)  # logged from our thread, never from the server's callback

    def _resend_loop(self) -> None:
        while (topic := self._resend.get()) is not None:
            with self._lock:
                latched = self._latched.get(topic)
            if latched is not None:
                latched[0].log(latched[1])

    def _latch(self, topic: str, channel, message) -> None:
        with self._lock:
            self._latched[topic] = (channel, message)
        channel.log(message)

    # --- robots ---------------------------------------------------------------------------------------

    def _admits(self, ns: str) -> bool:
        return ns in self.followed if self.followed is not None else True

    def _robot(self, ns: str) -> Robot | None:
        """The robot's record, made with its channels on its first message; None past :data:`MAX_ROBOTS`."""
        with self._lock:
            robot = self._robots.get(ns)
            if robot is not None:
                return robot
            if len(self._robots) >= MAX_ROBOTS:
                if not self._too_many_logged:
                    self._too_many_logged = True
                    log.warning("more than %d robot namespaces: '%s' and later ones are not served (use --namespace)",
                                MAX_ROBOTS, ns)
                return None
            t = lambda name: topics.robot_topic(ns, name)  # noqa: E731
            channels = {"tracked_pose": PoseInFrameChannel(t("tracked_pose"), context=self.context),
                        "odom": PoseInFrameChannel(t("odom"), context=self.context),
                        "scan": LaserScanChannel(t("scan"), context=self.context),
                        "goal_pose": PoseInFrameChannel(t("goal_pose"), context=self.context),
                        "trajectory": SceneUpdateChannel(t("trajectory"), context=self.context),
                        "trial_state": json_channel(t("trial_state"), TRIAL_STATE_SCHEMA, self.context)}
            robot = self._robots[ns] = Robot(ns, channels)
            return robot

    def _on_pose(self, ns: str, source: str, p: codecs.Pose2DStamped | codecs.Odom2D) -> None:
        robot = self._robot(ns)
        if robot is None:
            return
        ts = stamp(p.t)
        if robot.channels[source].has_sinks():
            robot.channels[source].log(PoseInFrame(timestamp=ts, frame_id=topics.MAP,
                                                   pose=planar_pose(p.x, p.y, p.yaw)))
        if (source == "tracked_pose") != (self.pose_source == "tracker"):
            return
        if self.tf.has_sinks():
            self.tf.log(FrameTransforms(transforms=[FrameTransform(
                timestamp=ts, parent_frame_id=topics.MAP, child_frame_id=topics.base_frame(ns),
                translation=Vector3(x=p.x, y=p.y, z=0.0), rotation=yaw_quaternion(p.yaw))]))
        now = time.monotonic()
        with self._lock:
            robot.pose = (p.x, p.y, p.yaw, p.t)
            last = robot.path[-1] if robot.path else None
            if last is None or math.hypot(p.x - last[0], p.y - last[1]) >= PATH_STEP:
                robot.path.append((p.x, p.y))
                if len(robot.path) > MAX_PATH_POINTS:
                    robot.path = robot.path[::2]
                robot.path_changed = True
            path = None
            if robot.path_changed and now - robot.path_sent >= PATH_PERIOD:
                path, robot.path_changed, robot.path_sent = list(robot.path), False, now
            state = self._state_due(robot, now)
        if path is not None:
            self._latch(robot.channels["trajectory"].topic(), robot.channels["trajectory"],
                        trajectory_scene(f"{topics.base_frame(ns)}/trajectory", path, p.t))
        if state is not None:
            self._send_state(robot, state)

    def _on_odom(self, ns: str, payload: bytes) -> None:
        """Odometry at 30 Hz is decoded only when it places the robot or a client watches it."""
        robot = self._robot(ns)
        if robot is None or (self.pose_source != "odom" and not robot.channels["odom"].has_sinks()):
            return
        odom = _decoded(keys.odom(ns), codecs.decode_odom, payload)
        if odom is not None:
            self._on_pose(ns, "odom", odom)

    def _on_scan(self, ns: str, payload: bytes) -> None:
        robot = self._robot(ns)
        if robot is None or not robot.channels["scan"].has_sinks():
            return
        scan = _decoded(keys.scan(ns), codecs.decode_scan, payload)
        if scan is None:
            return
        ranges = np.where(valid_returns(scan.ranges, scan.range_min, scan.range_max), scan.ranges, np.nan)
        end = scan.angle_min + scan.angle_increment * (len(ranges) - 1)
        robot.channels["scan"].log(LaserScan(
            timestamp=stamp(scan.t), frame_id=topics.base_frame(ns), pose=planar_pose(*SCAN_MOUNT[:2], z=SCAN_MOUNT[2]),
            start_angle=scan.angle_min, end_angle=end, ranges=ranges.tolist()))

    def _on_goal(self, ns: str, goal: codecs.Pose2DStamped) -> None:
        robot = self._robot(ns)
        if robot is None:
            return
        with self._lock:
            if robot.goal != (goal.x, goal.y):
                robot.goal = (goal.x, goal.y)
                self._restart_path(robot)
            state = self._state_due(robot, time.monotonic(), force=True)
        channel = robot.channels["goal_pose"]
        self._latch(channel.topic(), channel, PoseInFrame(timestamp=stamp(goal.t), frame_id=topics.MAP,
                                                         pose=planar_pose(goal.x, goal.y, goal.yaw)))
        self._send_state(robot, state)

    def _on_status(self, ns: str, part: str, status: dict) -> None:
        robot = self._robot(ns)
        if robot is None:
            return
        with self._lock:
            setattr(robot, part, status)
            state = self._state_due(robot, time.monotonic())
        if state is not None:
            self._send_state(robot, state)

    def _on_trial_event(self, key: str, event: dict) -> None:
        self.trial_events.log(finite(event))
        session_id = event.get("session_id")
        if self.sessions is not None and type(session_id) is int and session_id > 0:
            self.sessions.follow(session_id)
        try:
            ns = keys.check_namespace(str(event.get("ns", "")))
        except ValueError:
            return
        robot = self._robot(ns) if self._admits(ns) else None
        if robot is None:
            return
        with self._lock:
            robot.trial = event
            if event.get("type") == "trial_started":
                self._restart_path(robot)
            state = self._state_due(robot, time.monotonic(), force=True)
        self._send_state(robot, state)

    def _restart_path(self, robot: Robot) -> None:
        """A new trial: the trajectory starts again at the robot's pose (under the lock)."""
        robot.path = [robot.pose[:2]] if robot.pose else []
        robot.path_changed, robot.path_sent = True, -math.inf

    def _state_due(self, robot: Robot, now: float, force: bool = False) -> dict | None:
        """The trial state to send now, or None if one went out less than :data:`STATE_PERIOD` ago (under the
        lock)."""
        if not force and now - robot.state_sent < STATE_PERIOD:
            return None
        robot.state_sent = now
        distance = None
        if robot.pose is not None and robot.goal is not None:
            distance = math.hypot(robot.goal[0] - robot.pose[0], robot.goal[1] - robot.pose[1])
        pose = None if robot.pose is None else dict(zip(("x", "y", "yaw", "t"), robot.pose), source=self.pose_source)
        return {"namespace": robot.ns, "distance_to_goal": distance, "pose": pose,
                "goal": None if robot.goal is None else list(robot.goal), "trial": robot.trial, "agent": robot.agent,
                "tracker": robot.tracker}

    def _send_state(self, robot: Robot, state: dict) -> None:
        channel = robot.channels["trial_state"]
        self._latch(channel.topic(), channel, finite(state))

    # --- cameras --------------------------------------------------------------------------------------

    def _on_camera(self, key: str, payload: bytes) -> None:
        now = time.monotonic()
        with self._lock:
            camera = self._cameras.get(key)
            if camera is None:
                if len(self._cameras) >= MAX_ROBOTS:
                    return
                camera = self._cameras[key] = [CompressedImageChannel(topics.camera_topic(key), context=self.context),
                                               -math.inf]
            channel, due = camera
            if not channel.has_sinks() or now < due:
                return
            # On a schedule of camera_period (30 fps thinned to 10 is 10, not every 4th frame), restarted when late.
            camera[1] = due + self.camera_period if now - due < self.camera_period else now + self.camera_period
        image = _decoded(key, codecs.decode_compressed_image, payload)
        if image is None:
            return
        data, t, fmt = image
        channel.log(CompressedImage(timestamp=stamp(t), frame_id="camera", data=data, format=fmt))
