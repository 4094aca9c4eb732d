"""Launching the simulated hardware: the process entry points of ``arena sim robot`` and ``arena sim camera``.

``run_robot`` starts a :class:`sim.virtual_robot.VirtualRobot` with the models its flags choose
(:func:`robot_models`), optionally publishing camera frames too; ``run_camera`` renders robots from their
ground truth into one overhead camera (:class:`CameraPublisher`).
"""

from __future__ import annotations

import argparse
import logging
import math
import threading

import numpy as np

from domain.world import load_world
from wire import codecs, keys
from wire.lifecycle import Shutdown
from wire.options import zenoh_options
from wire.session import open_session
from wire.subscriber import subscribe

log = logging.getLogger(__name__)


def _resolution(text: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise ValueError(f"--resolution: expected WIDTHxHEIGHT like 1280x720, got {text!r}") from None
    if not (16 <= w <= 8192 and 16 <= h <= 8192):
        raise ValueError(f"--resolution: {w}x{h} is out of range")
    return w, h


class CameraPublisher:
    """Renders the robots into the overhead view and publishes JPEG ``CompressedImage`` frames.

    ``poses()`` returns ``[(x, y, yaw, marker_id, v, w), ...]`` for the render time. Frames are stamped with
    the simulated capture time. When rendering cannot keep up with the requested rate, frames are skipped
    (never delayed), as a real camera drops frames.
    """

    def __init__(self, world, session, args: argparse.Namespace, seed: int = 0) -> None:
        from domain.camera import CameraInfo, CameraPose, default_camera
        from sim.render import OverheadRenderer, RenderOptions

        width, height = _resolution(args.resolution)
        cam = CameraInfo.load(args.camera_info) if args.camera_info else default_camera(world, width, height)
        if args.write_camera_info:
            cam.save(args.write_camera_info)
        if not 1 <= args.jpeg_quality <= 100:
            raise ValueError(f"--jpeg-quality must be 1-100, got {args.jpeg_quality}")
        if not args.fps > 0:
            raise ValueError(f"--fps must be > 0, got {args.fps}")
        self.renderer = OverheadRenderer(world, cam, CameraPose.from_world(world), RenderOptions(), seed=seed)
        self.period = 1.0 / args.fps
        self.quality = args.jpeg_quality
        self.pub = session.declare_publisher(keys.camera_image())
        self.frames = 0
        self._next = -math.inf

    def maybe_publish(self, t: float, poses) -> None:
        import cv2

        from sim.render import RobotView

        if t < self._next:
            return
        self._next = max(self._next + self.period, t) if self._next > -math.inf else t + self.period
        views = [RobotView(pose=(x, y, yaw), marker_id=mid, velocity=(v, w)) for x, y, yaw, mid, v, w in poses]
        frame, _truth = self.renderer.render(robots=views, t=t)
        ok, jpeg = cv2.imencode(".jpg", frame, [cv2.IMWRITE_JPEG_QUALITY, self.quality])
        if ok:
            self.pub.put(codecs.encode_compressed_image(jpeg.tobytes(), t))
            self.frames += 1


def robot_models(args: argparse.Namespace):
    """(Realism, LidarModel, OdometryModel) for ``arena sim robot``'s flags: the realistic models by default,
    the paper's ideal ones with ``--ideal``; ``--latency`` applies to either."""
    from sim import kinematics
    from sim.lidar import LidarModel
    from sim.virtual_robot import OdometryModel

    realistic_only = {"--lidar-driver": args.lidar_driver, "--odom-scale-error": args.odom_scale_error,
                      "--odom-slip": args.odom_slip}
    if args.ideal:
        given = [flag for flag, value in realistic_only.items() if value is not None]
        if given:
            raise ValueError(f"{', '.join(given)}: only for the realistic models, not with --ideal")
        latency = 0.0 if args.latency is None else args.latency
        return kinematics.Realism(latency=latency), LidarModel.ideal(), OdometryModel.ideal()
    realism = kinematics.Realism.realistic() if args.latency is None else kinematics.Realism.realistic(args.latency)
    defaults = OdometryModel.realistic()
    odometry = OdometryModel.realistic(
        wheel_scale_error=defaults.wheel_scale_error if args.odom_scale_error is None else args.odom_scale_error,
        slip_noise=defaults.slip_noise if args.odom_slip is None else args.odom_slip)
    return realism, LidarModel.realistic(args.lidar_driver or "lds01"), odometry


def battery_model(args: argparse.Namespace):
    """The :class:`sim.battery.BatteryModel` of ``--battery-drain`` and ``--battery-charge``."""
    from sim.battery import BatteryModel

    return BatteryModel(drain=args.battery_drain, charge=args.battery_charge)


def run_robot(args: argparse.Namespace) -> int:
    from sim.virtual_robot import VirtualRobot

    world = load_world(args.world)
    realism, scanner, odometry = robot_models(args)
    battery = battery_model(args)
    shutdown = Shutdown()
    session = open_session(zenoh_options(args))
    robot = VirtualRobot(world, session, args.namespace, speed=args.speed, seed=args.seed, spawn=args.spawn,
                         realism=realism, scanner=scanner, odometry=odometry, battery=battery)
    on_tick = None
    if args.camera:
        camera = CameraPublisher(world, session, args, seed=args.seed)

        def on_tick(t: float) -> None:
            s = robot.state  # the truth, never the drifting odometry
            camera.maybe_publish(t, [(s.x, s.y, s.yaw, args.marker_id, s.v, s.w)])

    name = args.namespace or "(no namespace)"
    models = ("ideal sensor and actuation" if args.ideal else
              f"realistic: lidar driver {scanner.driver}, latency {realism.latency:g} s, "
              f"odometry scale error +-{odometry.wheel_scale_error:g}, slip {odometry.slip_noise:g}")
    models += f"; battery {robot.battery.voltage():.2f} V, draining x{battery.drain:g}"
    print(f"virtual robot {name} in {world.name} at {robot.pose()}, speed x{args.speed}, {models}"
          f"{', camera on' if args.camera else ''}; ready", flush=True)
    try:
        robot.run(shutdown, on_tick=on_tick)
    finally:
        robot.close()
        session.close()
    return 0


class _TruthFollower:
    """Latest ground-truth pose of each robot (``arena/NS/sim/truth``, not the drifting ``odom``),
    extrapolated to the render time."""

    def __init__(self, session, robots: list[tuple[str, int]]) -> None:
        self._lock = threading.Lock()
        self.latest: dict[str, codecs.Odom2D] = {}
        self.markers = dict(robots)
        self._subs = [subscribe(session, keys.sim_truth(ns), codecs.decode_odom,
                                lambda _key, truth, ns=keys.check_namespace(ns): self._on_truth(ns, truth))
                      for ns, _ in robots]

    def _on_truth(self, ns: str, truth: codecs.Odom2D) -> None:
        with self._lock:
            self.latest[ns] = truth

    def poses(self, t: float):
        from sim.kinematics import integrate

        with self._lock:
            items = list(self.latest.items())
        out = []
        for ns, o in items:
            dt = min(max(t - o.t, 0.0), 0.1)
            x, y, yaw = (float(a) for a in integrate(np.array([o.x, o.y, o.yaw]), o.v, o.w, dt))
            out.append((x, y, yaw, self.markers[ns], o.v, o.w))
        return out


def run_camera(args: argparse.Namespace) -> int:
    from sim.virtual_robot import SimClock

    world = load_world(args.world)
    shutdown = Shutdown()
    session = open_session(zenoh_options(args))
    follower = _TruthFollower(session, args.robot)
    camera = CameraPublisher(world, session, args, seed=args.seed)
    clock = SimClock(args.speed)
    print(f"camera over {world.name} rendering {', '.join(ns or '(none)' for ns, _ in args.robot)}; ready", flush=True)
    try:
        t = clock.now()
        while not shutdown.requested:
            t += camera.period
            clock.sleep_until(t)
            camera.maybe_publish(t, follower.poses(t))
            if clock.now() - t > 1.0:
                t = clock.now()
    finally:
        session.close()
    return 0
