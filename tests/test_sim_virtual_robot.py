"""The virtual robot as a real process over Zenoh: sensors, motion, command timeout, collision, reset; the
realistic models it runs by default (LDS-01 no-return readings, command latency, drifting odometry) against
``--ideal``; the simulated cameras render the ground truth, not the odometry."""

from __future__ import annotations

import json
import math
import queue
import threading
import time

import cv2
import numpy as np
import pytest

from arena.processes import ProcessGroup, arena_argv
from domain.camera import CameraInfo, CameraPose, project
from domain.world import load_world
from sim.virtual_robot import SimClock
from wire import codecs, keys
from wire.session import open_session
from wire.subscriber import decode_json, subscribe

SPEED = 4.0
NS = "tb3_1"
MOUNT_X = -0.032  # m: base_scan behind base_link (TurtleBot3 Burger URDF), the realistic scanner's mount


class Robot:
    def __init__(self, session, child, clock: SimClock, args: tuple[str, ...]) -> None:
        self.session, self.child, self.clock, self.args = session, child, clock, args

    @property
    def ideal(self) -> bool:
        return "--ideal" in self.args


@pytest.fixture
def robot(zenoh_ports, request, tmp_path):
    """``arena sim robot`` in stage1, seed 3; ``request.param``: (speed, extra arguments), default (SPEED, ())."""
    speed, extra = getattr(request, "param", (SPEED, ()))
    epoch = time.time()  # the child's simulated clock and this process's agree (ARENA_SIM_EPOCH)
    with ProcessGroup(env={"ARENA_SIM_EPOCH": repr(epoch)}) as group:
        child = group.start("robot", arena_argv("sim", "robot", "--world", "stage1", "--namespace", NS,
                                                "--speed", str(speed), "--seed", "3", *extra))
        group.wait_for_line(child, "ready", timeout=30)
        session = open_session()
        yield Robot(session, child, SimClock(speed, epoch), tuple(extra))
        session.close()


IDEAL = (SPEED, ("--ideal",))
REALISTIC = (SPEED, ())


class Feed:
    """Messages of one robot, collected by real subscribers."""

    def __init__(self, session) -> None:
        self.odom: queue.Queue = queue.Queue()
        self.truth: queue.Queue = queue.Queue()
        self.scans: queue.Queue = queue.Queue()
        self.events: queue.Queue = queue.Queue()
        subscribe(session, keys.odom(NS), codecs.decode_odom, lambda k, m: self.odom.put(m))
        subscribe(session, keys.sim_truth(NS), codecs.decode_odom, lambda k, m: self.truth.put(m))
        subscribe(session, keys.scan(NS), codecs.decode_scan, lambda k, m: self.scans.put(m))
        subscribe(session, keys.sim_event(NS), decode_json, lambda k, m: self.events.put(m))

    @staticmethod
    def latest(q: queue.Queue, timeout: float = 10.0):
        item = q.get(timeout=timeout)
        while not q.empty():
            item = q.get_nowait()
        return item

    @staticmethod
    def drain(q: queue.Queue) -> list:
        out = []
        while not q.empty():
            out.append(q.get_nowait())
        return out


def _reset(session, payload: dict) -> dict:
    replies = list(session.get(keys.sim_reset(NS), payload=json.dumps(payload), timeout=5.0))
    assert replies, "no reply from the reset queryable"
    return json.loads(replies[0].ok.payload.to_bytes())


def _drive(session, v: float, w: float, sim_seconds: float, speed: float = SPEED) -> None:
    pub = session.declare_publisher(keys.cmd_vel(NS))
    end = time.monotonic() + sim_seconds / speed
    while time.monotonic() < end:
        pub.put(codecs.encode_twist(v, w))
        time.sleep(0.02)


def _true_distances(x: float, y: float, yaw: float, mount_x: float = 0.0) -> np.ndarray:
    """Exact distances of the 360 beams (1 deg from the heading) from a scanner ``mount_x`` ahead of (x, y)."""
    world = load_world("stage1")
    origin = np.array([[x + mount_x * math.cos(yaw), y + mount_x * math.sin(yaw)]])
    return world.obstacles.cast(origin, np.array([yaw]), np.radians(np.arange(360)))[0]


@pytest.mark.parametrize("robot", [IDEAL], indirect=True)
def test_scan_matches_the_world_and_runs_at_5_hz_sim_time(robot):
    feed = Feed(robot.session)
    scans = [feed.scans.get(timeout=15) for _ in range(6)]
    gaps = np.diff([s.t for s in scans])
    # Scans are stamped on the simulated clock every 0.2 s; a starved machine may make it skip ahead once.
    assert np.median(gaps) == pytest.approx(0.2, abs=0.01), gaps
    s = scans[-1]
    assert len(s.ranges) == 360 and s.angle_increment == pytest.approx(np.radians(1), rel=1e-6)
    # From the spawn (0, 0, yaw 0) in stage 1 every wall face is 1.85 m away along the axes.
    for beam in (0, 90, 180, 270):
        assert s.ranges[beam] == pytest.approx(1.85, abs=0.05)
    assert s.ranges[45] == pytest.approx(1.85 * np.sqrt(2), abs=0.05)


CORNER = (-1.5, -1.5, math.pi / 4)  # facing the far corner: the beams ahead see more than 3.5 m


@pytest.mark.parametrize("robot, no_return", [((SPEED, ()), 0.0), ((SPEED, ("--lidar-driver", "rep117")), math.inf)],
                         indirect=["robot"], ids=["lds01", "rep117"])
def test_realistic_scan_publishes_no_return_as_its_driver_does(robot, no_return):
    feed = Feed(robot.session)
    assert _reset(robot.session, dict(zip("xy", CORNER[:2]), yaw=CORNER[2]))["ok"]
    reset_at = next(e for e in iter(lambda: feed.events.get(timeout=10), None) if e["type"] == "reset")["t"]
    scan = next(s for s in iter(lambda: feed.scans.get(timeout=10), None) if s.t > reset_at + 0.25)
    assert (scan.range_min, scan.range_max) == pytest.approx((0.12, 3.5))
    truth = _true_distances(*CORNER, mount_x=MOUNT_X)
    far = truth > 3.5
    assert far.sum() > 20, "the pose must have beams that see past 3.5 m"
    blank = (scan.ranges == 0.0) if no_return == 0.0 else np.isinf(scan.ranges)
    assert blank[far].all(), f"beams past 3.5 m read {scan.ranges[far & ~blank]}"
    assert not np.isnan(scan.ranges).any()
    if no_return == 0.0:
        assert np.isfinite(scan.ranges).all()
    else:
        assert not (scan.ranges == 0.0).any()
    # every other reading is a return near the truth (3.5 % of the range, 1 cm under 0.5 m) or a dropout
    near = ~far & (truth < 3.3)
    ok = np.abs(scan.ranges - truth) < 4 * np.maximum(0.035 * truth, 0.01)
    assert (ok | blank)[near].all()
    assert ok[near].mean() > 0.8, f"only {ok[near].mean():.0%} of the beams within range returned"


@pytest.mark.parametrize("robot", [IDEAL, REALISTIC], indirect=True, ids=["ideal", "realistic"])
def test_drives_stops_after_command_timeout_and_resets(robot):
    session = robot.session
    feed = Feed(session)
    start = Feed.latest(feed.odom)
    _drive(session, 0.15, 0.0, sim_seconds=2.0)
    moving = Feed.latest(feed.odom)
    # realistic: motor noise (0.01 m/s) and the wheels' odometry errors on the reported speed
    assert moving.x - start.x > 0.2 and moving.v == pytest.approx(0.15, abs=1e-6 if robot.ideal else 0.05)
    time.sleep(1.0 / SPEED + 0.3)  # > 0.5 s simulated with no command
    a = Feed.latest(feed.odom)
    time.sleep(0.3)
    b = Feed.latest(feed.odom)
    assert a.v == 0.0 and b.x == pytest.approx(a.x), "the robot must stop when commands stop"
    assert Feed.latest(feed.truth).v == 0.0, "a stopped robot stands still (no motor noise at rest)"
    assert _reset(session, {})["ok"]
    time.sleep(0.2)
    back = Feed.latest(feed.odom)
    assert (back.x, back.y) == pytest.approx((0.0, 0.0), abs=1e-6)
    reply = _reset(session, {"x": 1.8, "y": 0.0, "yaw": 0.0})  # the body would overlap the east wall
    assert not reply["ok"] and "obstacle" in reply["error"]
    assert not _reset(session, {"x": 3.0, "y": 0.0})["ok"]  # outside the arena
    assert not _reset(session, {"x": "north"})["ok"]


def test_collision_freezes_the_robot_and_is_reported(robot):
    session = robot.session
    feed = Feed(session)
    assert _reset(session, {"x": 1.6, "y": 0.0, "yaw": 0.0})["ok"]
    _drive(session, 0.15, 0.0, sim_seconds=3.0)  # 0.45 m towards a wall 0.25 m away
    events = Feed.drain(feed.events)
    collision = [e for e in events if e["type"] == "collision"]
    assert collision, f"no collision event in {events}"
    final = Feed.latest(feed.truth)
    assert 1.85 - final.x >= 0.105 - 0.01, "the robot body must not pass into the wall"
    assert final.v == 0.0 and Feed.latest(feed.odom).v == 0.0


LATENCY = 0.4  # s: well above a tick (1/30 s) and Zenoh's delivery on loopback


@pytest.mark.parametrize("robot, latency", [((1.0, ("--latency", str(LATENCY))), LATENCY), ((1.0, ("--ideal",)), 0.0)],
                         indirect=["robot"], ids=["latency", "ideal"])
def test_a_command_takes_effect_after_the_latency(robot, latency):
    session = robot.session
    feed = Feed(session)
    Feed.latest(feed.truth)  # the robot's publications reach us: the link is up
    time.sleep(0.5)
    assert Feed.latest(feed.truth).v == 0.0, "at rest before the first command"
    Feed.drain(feed.truth)
    pub = session.declare_publisher(keys.cmd_vel(NS))
    sent = robot.clock.now()  # the robot's simulated clock (same epoch)
    end = time.monotonic() + latency + 1.0
    while time.monotonic() < end:  # speed 1: wall seconds are simulated seconds
        pub.put(codecs.encode_twist(0.15, 0.0))
        time.sleep(0.02)
    samples = Feed.drain(feed.truth)
    moving = [m for m in samples if m.v != 0.0]
    assert moving, "the robot never moved"
    delay = moving[0].t - sent
    assert latency - 0.02 <= delay <= latency + 0.2, f"the command took effect {delay:.3f} s after it was sent"
    assert max(m.v for m in samples) == pytest.approx(0.15, abs=0.05)


# Seed 2 gives tb3_1 wheel scale errors of +0.82 % and +0.13 %: a drift of about 1 cm and 0.05 rad per metre.
@pytest.mark.parametrize("robot", [(SPEED, ("--seed", "2")), (SPEED, ("--seed", "2", "--ideal"))], indirect=True,
                         ids=["realistic", "ideal"])
def test_odom_drifts_from_the_truth_unless_ideal_and_a_reset_puts_it_back(robot):
    session = robot.session
    odom, truth = {}, {}
    lock = threading.Lock()

    def keep(store):
        def on(_key, m):
            with lock:
                store[m.t] = m
        return on

    subscribe(session, keys.odom(NS), codecs.decode_odom, keep(odom))
    subscribe(session, keys.sim_truth(NS), codecs.decode_odom, keep(truth))

    def latest_pair():
        time.sleep(0.3)
        with lock:
            t = max(set(odom) & set(truth))
            return odom[t], truth[t]

    _drive(session, 0.15, 0.75, sim_seconds=6.0)  # about 0.9 m around a circle of 0.2 m radius
    time.sleep(1.0 / SPEED + 0.3)  # stopped (command timeout)
    o, s = latest_pair()
    assert math.hypot(s.x, s.y) > 0.1, f"the robot should have driven, truth says {s}"
    position = math.hypot(o.x - s.x, o.y - s.y)
    yaw = abs((o.yaw - s.yaw + math.pi) % (2 * math.pi) - math.pi)
    if robot.ideal:
        assert (o.x, o.y, o.yaw) == (s.x, s.y, s.yaw), "ideal odometry is the truth"
    else:
        assert position > 0.002 or yaw > 0.01, f"odometry should drift: {position * 1000:.2f} mm, {yaw:.4f} rad"
        assert position < 0.1 and yaw < 0.2, f"implausible drift over 1 m: {position:.3f} m, {yaw:.3f} rad"
    assert _reset(session, {"x": 0.5, "y": -0.5, "yaw": 1.0})["ok"]
    o, s = latest_pair()
    assert (o.x, o.y, o.yaw) == (s.x, s.y, s.yaw) == pytest.approx((0.5, -0.5, 1.0))


# --- the simulated cameras render the truth --------------------------------------------------------------
MARKER_HEIGHT = 0.20  # m: sim.render.RenderOptions.marker_height


def _marker_centre(frame_bgr: np.ndarray, marker_id: int = 0) -> np.ndarray | None:
    detector = cv2.aruco.ArucoDetector(cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50),
                                       cv2.aruco.DetectorParameters())
    corners, ids, _ = detector.detectMarkers(cv2.cvtColor(frame_bgr, cv2.COLOR_BGR2GRAY))
    if ids is None or marker_id not in ids.ravel():
        return None
    return corners[list(ids.ravel()).index(marker_id)][0].mean(axis=0)


def _pixel(cam, mount, x: float, y: float) -> np.ndarray:
    return project(np.array([[x, y, MARKER_HEIGHT]]), cam, mount)[0]


class Frames:
    def __init__(self, session) -> None:
        self.q: queue.Queue = queue.Queue()
        subscribe(session, keys.camera_image(), codecs.decode_compressed_image, lambda _k, m: self.q.put(m))

    def next_after(self, t: float, timeout: float = 20.0) -> np.ndarray:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            try:
                image = self.q.get(timeout=1.0)
            except queue.Empty:
                continue
            data, stamp, _format = image
            if stamp > t:
                return cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
        raise AssertionError("no camera frame")


def test_sim_camera_renders_the_truth_not_odom(zenoh_ports, tmp_path):
    """``arena sim camera`` draws a robot where ``arena/NS/sim/truth`` puts it, whatever ``odom`` says."""
    world = load_world("stage1")
    info = tmp_path / "camera.yaml"
    with ProcessGroup() as group:
        camera = group.start("camera", arena_argv("sim", "camera", "--world", "stage1", "--robot", f"0={NS}",
                                                  "--fps", "5", "--write-camera-info", str(info)))
        group.wait_for_line(camera, "ready", timeout=30)
        cam, mount = CameraInfo.load(info), CameraPose.from_world(world)
        session = open_session()
        try:
            frames = Frames(session)
            truth_pub = session.declare_publisher(keys.sim_truth(NS))
            odom_pub = session.declare_publisher(keys.odom(NS))
            truth, drifted = (-0.8, 0.5, 0.3), (0.6, -0.4, 2.0)
            deadline = time.monotonic() + 30
            while True:
                now = time.time()
                truth_pub.put(codecs.encode_odom(*truth, 0.0, 0.0, now, frame_id="map"))
                odom_pub.put(codecs.encode_odom(*drifted, 0.0, 0.0, now))
                found = _marker_centre(frames.next_after(now))
                if found is not None:
                    break
                assert time.monotonic() < deadline, "the camera never drew the robot"
        finally:
            session.close()
    assert np.linalg.norm(found - _pixel(cam, mount, *truth[:2])) < 3.0
    assert np.linalg.norm(found - _pixel(cam, mount, *drifted[:2])) > 100


@pytest.mark.parametrize("robot", [(SPEED, ("--camera", "--fps", "5", "--seed", "2", "--odom-scale-error", "0.45"))],
                         indirect=True)
def test_robot_camera_renders_the_truth_not_odom(robot):
    """``arena sim robot --camera`` draws itself where it truly is (here with odometry made badly wrong)."""
    session = robot.session
    world = load_world("stage1")
    feed, frames = Feed(session), Frames(session)
    _drive(session, 0.15, 0.75, sim_seconds=6.0)
    time.sleep(1.0 / SPEED + 0.3)  # stopped
    s, o = Feed.latest(feed.truth), Feed.latest(feed.odom)
    cam = default_camera_of(world)
    mount = CameraPose.from_world(world)
    truth_px, odom_px = _pixel(cam, mount, s.x, s.y), _pixel(cam, mount, o.x, o.y)
    assert np.linalg.norm(truth_px - odom_px) > 30, f"odometry should be far off here: truth {s}, odom {o}"
    found = _marker_centre(frames.next_after(s.t))
    assert found is not None, "no marker in the frame"
    assert np.linalg.norm(found - truth_px) < 3.0, (found, truth_px, odom_px)


def default_camera_of(world):
    from domain.camera import default_camera

    return default_camera(world, 1280, 720)


# --- the physics and the sweep, stepped by hand (in process, on a real Zenoh session) ----------------------
class ManualClock:
    def __init__(self, t: float = 1000.0) -> None:
        self.t = t

    def now(self) -> float:
        return self.t


@pytest.fixture
def bare_session(zenoh_ports):
    session = open_session()
    yield session
    session.close()


def _stepped_robot(session, **models):
    from sim.virtual_robot import VirtualRobot

    robot = VirtualRobot(load_world("stage1"), session, "tb3_hand", **models)
    robot.clock = ManualClock()
    return robot


def test_a_command_acts_from_exactly_its_arrival_plus_the_latency(bare_session):
    from sim.kinematics import Realism
    from sim.lidar import LidarModel
    from sim.virtual_robot import OdometryModel

    robot = _stepped_robot(bare_session, realism=Realism(latency=0.1), scanner=LidarModel.ideal(),
                           odometry=OdometryModel.ideal())
    dt = 1 / 30
    robot.clock.t = 1000.01
    robot._on_cmd("cmd_vel", (0.15, 0.0))  # takes effect at 1000.11, inside the tick (1000.1, 1000.1333]
    t = 1000.0
    for _ in range(6):
        t += dt
        robot.step(t, dt)
        assert robot.state.x == pytest.approx(0.15 * max(0.0, t - 1000.11), abs=1e-9), t
    assert robot.state.x > 0.05 * 0.15


def test_each_beam_is_cast_from_the_pose_at_its_measurement_time(bare_session):
    """A robot turning on the spot: beam i is measured (1 - (i + 1) / 360) * 0.2 s before the scan's stamp,
    from the scanner 0.032 m behind the centre at the heading of that moment."""
    from sim import lidar
    from sim.kinematics import Realism
    from sim.virtual_robot import OdometryModel

    noiseless = lidar.LidarModel.realistic().replace(noise_sigma=0.0, noise_fraction=0.0, dropout=0.0,
                                                     glancing_dropout=0.0)
    robot = _stepped_robot(bare_session, realism=Realism(), scanner=noiseless, odometry=OdometryModel.ideal())
    scans: queue.Queue = queue.Queue()
    subscribe(bare_session, keys.scan("tb3_hand"), codecs.decode_scan, lambda _k, m: scans.put(m))
    robot.clock.t = 1000.0
    robot._on_cmd("cmd_vel", (0.0, 2.0))
    dt, t = 1 / 30, 1000.0
    for _ in range(12):
        t += dt
        robot.step(t, dt)
    poses = robot.beam_poses(t)
    lags = noiseless.beam_lags()
    end = np.array(robot.pose())
    np.testing.assert_allclose(poses[:, :2], np.broadcast_to(end[:2], (360, 2)), atol=1e-12)
    expected_yaw = end[2] - 2.0 * lags
    np.testing.assert_allclose(np.cos(poses[:, 2]), np.cos(expected_yaw), atol=1e-9)
    np.testing.assert_allclose(np.sin(poses[:, 2]), np.sin(expected_yaw), atol=1e-9)
    robot.publish_scan(t)
    scan = scans.get(timeout=10)
    swept = lidar.sense(robot.obstacles, poses[None], noiseless)[0]
    np.testing.assert_array_equal(scan.ranges, swept)
    still = lidar.sense(robot.obstacles, end[None], noiseless)[0]
    assert np.abs(scan.ranges - still).max() > 0.05, "a turning robot's scan is skewed by the sweep"
    assert scan.t == pytest.approx(t, abs=1e-6)  # stamped at the last beam


def test_flags_choose_the_models():
    from arena.cli import build_parser
    from sim.kinematics import Realism
    from sim.launch import robot_models
    from sim.lidar import LidarModel
    from sim.virtual_robot import OdometryModel

    def models(*flags):
        return robot_models(build_parser().parse_args(["sim", "robot", *flags]))

    realism, scanner, odometry = models()
    assert (realism, scanner, odometry) == (Realism.realistic(), LidarModel.realistic("lds01"), OdometryModel.realistic())
    assert realism.latency == 0.05 and scanner.no_return == 0.0 and odometry.wheel_scale_error == 0.01
    assert models("--lidar-driver", "rep117")[1].no_return == math.inf
    assert models("--latency", "0.2")[0] == Realism.realistic(latency=0.2)
    odometry = models("--odom-scale-error", "0.02", "--odom-slip", "0")[2]
    assert odometry == OdometryModel(wheel_scale_error=0.02, slip_noise=0.0)
    assert models("--ideal") == (Realism(), LidarModel.ideal(), OdometryModel.ideal())
    assert models("--ideal", "--latency", "0.1")[0] == Realism(latency=0.1)
    with pytest.raises(ValueError, match="--lidar-driver"):
        models("--ideal", "--lidar-driver", "lds01")
    with pytest.raises(ValueError, match="latency"):
        models("--latency", "-0.1")
