"""The live tracker: frames in, each robot's pose and health out over Zenoh.

Per frame and whitelisted robot: ``geometry_msgs/PoseStamped`` (stamp = the frame's capture time) on
``[NS/]tracked_pose`` unless the robot is lost, and a JSON status on ``arena/NS/tracker/status`` whenever
its state changes and at least every ``status_period`` seconds. A lost robot publishes its lost status and
no pose. The status carries the marker's outline in the frame (``corners``: 4 pixels, ArUco order, of the
marker at the filtered pose; corner 0 -> 1 is the heading; null when lost), so a viewer can draw the
detection over the camera image without running anything of the tracker, and ``frames_by_state``: how many
frames left the robot tracking (measured in that frame: pose published), coasting (not measured, e.g. the
marker not found or its measurement gated: predicted pose published) or lost (no pose). With the source's
``dropped`` and ``faults`` it accounts for every frame that arrived without giving a pose. The poses come from the same
:class:`~tracker.pipeline.TrackerPipeline` as offline replay.
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import time
from collections import Counter, deque

import numpy as np

from domain.json_safe import finite
from tracker.pipeline import RobotPose, TrackerPipeline
from wire import codecs, keys

log = logging.getLogger(__name__)


class TrackerNode:
    """Publishes the pipeline's output for each frame handed to :meth:`handle`.

    The publishers exist from the start; the pipeline may come later (:attr:`pipeline`), since without a
    floor file it is calibrated on the first frame.
    """

    def __init__(self, session, robots, pipeline: TrackerPipeline | None = None, status_period: float = 0.1,
                 source=None) -> None:
        self.pipeline = pipeline
        self.source = source  # a tracker.sources.FrameSource, for its faults in the status
        self.status_period = status_period
        robots = list(robots)
        self._pose_pubs = {ns: session.declare_publisher(keys.tracked_pose(ns)) for ns in robots}
        self._status_pubs = {ns: session.declare_publisher(keys.tracker_status(ns)) for ns in robots}
        self._alive = [session.liveliness().declare_token(keys.tracker_alive(ns)) for ns in robots]
        self._last_status: dict[str, tuple[str, float]] = {}
        self._states = {ns: Counter() for ns in robots}  # frames by the robot's state after each
        self.latencies: deque[float] = deque(maxlen=600)  # seconds, frame in -> poses published

    def handle(self, image: np.ndarray, t: float) -> list[RobotPose]:
        """Track one frame (capture time ``t``) and publish the poses; returns them."""
        received = time.perf_counter()
        if self.pipeline is None:
            raise RuntimeError("TrackerNode.handle before a pipeline was attached")
        poses = self.pipeline.process(image, t)
        for p in poses:
            if p.valid:
                self._pose_pubs[p.namespace].put(codecs.encode_pose_stamped(p.x, p.y, p.yaw, p.t, "map"))
            self._states[p.namespace][p.state] += 1
        self.latencies.append(time.perf_counter() - received)
        now = time.monotonic()
        due = [p for p in poses if self._status_due(p, now)]
        pipe = self.pipeline.status() if due else None
        for p in due:
            self._status_pubs[p.namespace].put(json.dumps(self.status(p, pipe)))
            self._last_status[p.namespace] = (p.state, now)
        return poses

    def _status_due(self, pose: RobotPose, now: float) -> bool:
        state, sent = self._last_status.get(pose.namespace, ("", -math.inf))
        return pose.state != state or now - sent >= self.status_period

    def status(self, pose: RobotPose, pipe: dict | None = None) -> dict:
        """The JSON status of one robot after the latest frame (``pipe``: the pipeline's status, if at hand)."""
        pipe = pipe or self.pipeline.status()
        lat = np.array(self.latencies) * 1e3 if self.latencies else np.zeros(1)
        out = {
            "state": pose.state, "valid": pose.valid, "confidence": round(pose.confidence, 3),
            **{k: finite(round(float(getattr(pose, k)), 5)) for k in ("x", "y", "yaw")}, "stamp": pose.t,
            "marker_id": pose.marker_id, "fps": pipe["fps"], "latency_ms": round(float(lat[-1]), 3),
            "latency_p95_ms": round(float(np.percentile(lat, 95)), 3), "frames": pipe["frames"],
            "found_by": pipe["found_by"], "faults": pipe["faults"], "corners": self._corners(pose),
            "frames_by_state": dict(self._states[pose.namespace]),
        }
        if self.source is not None:
            out["source"] = self.source.status().to_dict()
        return out

    def _corners(self, pose: RobotPose) -> list[list[float]] | None:
        """The marker's corners in the raw frame (pixels, 0.1 px) at the robot's filtered pose."""
        if not pose.valid:
            return None
        px = self.pipeline.measurer.marker_corners(pose.x, pose.y, pose.yaw)
        return [[round(float(u), 1), round(float(v), 1)] for u, v in px] if np.all(np.isfinite(px)) else None


def add_run_command(subparsers) -> argparse.ArgumentParser:
    """``arena tracker run``: called by ``tracker/cli.py`` with the ``tracker`` group's subparsers."""
    from tracker.options import add_model_args
    from wire.options import add_zenoh_args

    p = subparsers.add_parser(
        "run", help="track robots live and publish their poses over Zenoh",
        description="The live overhead tracker: publishes [NS/]tracked_pose (PoseStamped, stamp = capture time) "
                    "and arena/NS/tracker/status (JSON) for each whitelisted robot.")
    p.add_argument("--source", default="zenoh",
                   help="camera index or /dev/videoN, stream URL, video, image folder/glob, or zenoh[:CAMERA] "
                        "(default: the simulator's camera over Zenoh)")
    add_model_args(p)
    p.add_argument("--status-period", type=float, default=0.1, metavar="S",
                   help="publish each robot's status at least this often (default %(default)s s)")
    add_zenoh_args(p)
    p.set_defaults(func=run_node)
    return p


def run_node(args: argparse.Namespace) -> int:
    from domain.camera import CameraInfo
    from tracker.calibration import CalibrationError
    from tracker.config import parse_whitelist
    from tracker.options import load_config
    from tracker.sources import open_source
    from wire.lifecycle import Shutdown
    from wire.options import zenoh_options
    from wire.session import open_session

    shutdown = Shutdown()
    cam = CameraInfo.load(args.camera)
    session = open_session(zenoh_options(args))
    try:
        with open_source(args.source, size=(cam.width, cam.height), zenoh_options=zenoh_options(args),
                         session=session, gray=True) as source:  # Zenoh frames decode to gray, all the pipeline reads
            node = TrackerNode(session, parse_whitelist(args.robot).values(), status_period=args.status_period,
                               source=source)
            print(f"tracker: reading {args.source}, ready", flush=True)
            failed = None  # the last floor calibration error, logged once
            while not shutdown.requested and not source.ended:
                frame = source.read(timeout=0.5)
                if frame is None:
                    continue
                if node.pipeline is None:  # without a --floor file the first usable frame calibrates the floor
                    try:
                        node.pipeline = TrackerPipeline(load_config(args, frame.image))
                    except CalibrationError as exc:  # e.g. a floor marker hidden by someone walking by
                        if args.floor:  # a bad floor file does not get better
                            raise
                        if str(exc) != failed:
                            log.warning("floor calibration failed, retrying on the next frames: %s", exc)
                            failed = str(exc)
                        continue
                    log.info("tracking %s", node.pipeline.config.whitelist)
                node.handle(frame.image, frame.t)
    finally:
        session.close()
    return 0
