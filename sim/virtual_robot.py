"""The virtual robot: a TurtleBot3 Burger with a Zenoh bridge, as far as the rest of the system can tell.

It subscribes ``cmd_vel`` (each twist held to the Burger's limits, 0.22 m/s and 2.84 rad/s, as its firmware
does, whatever the model: :func:`domain.robot.clamp_twist`), publishes a 360-beam ``scan`` at 5 Hz and wheel
odometry ``odom`` at 30 Hz, stops when no command arrived for 0.5 s (as the real robot's motor timeout does),
stops on collision and when its centre leaves the arena's bounds (a world whose walls leave gaps), reports
both on ``arena/NS/sim/event`` and stays stopped until reset, and can be reset to its spawn or a given pose
through the ``arena/NS/sim/reset`` queryable, so the evaluation service can run whole sessions without a
person. The ground truth goes out on the simulation-only key ``arena/NS/sim/truth`` (what the simulated camera
renders).

By default it behaves like the real robot as far as that is modelled (``arena sim robot``; ``--ideal`` gives
the paper's simulator: an exact, instantaneous scanner at the robot centre, commands applied as sent, exact
odometry):

* scan: :meth:`sim.lidar.LidarModel.realistic` (range limits, distance-dependent noise, dropouts, the rear
  mount, the 0.2 s sweep; see ``sim/lidar.py`` for the sources), each beam cast from the interpolated true
  pose at that beam's measurement time (a short history of the 30 Hz physics ticks), no return published as
  0.0 (``lds01``: what ``hls_lfcd_lds_driver`` publishes) or inf (``rep117``). ``range_min``/``range_max`` in
  the message are the model's (0.12 m / 3.5 m, LDS-01 datasheet). Stamp: the last beam's time (the LDS-01
  driver stamps a scan once it has read the whole revolution).
* actuation: :meth:`sim.kinematics.Realism.realistic`: a command takes effect ``latency`` s after it arrived
  (0.05 s by default: Zenoh bridge, DDS and the OpenCR's serial link; a queue of timestamped commands, the
  tick split where one takes effect), the firmware's clamp (0.22 m/s, 2.84 rad/s, then each wheel to
  0.22 m/s), the acceleration limit and motor noise (only while the wheels turn: a robot at rest stays put).
  The 0.5 s motor timeout counts from when a command takes effect, as the firmware sees it.
* odometry: :class:`OdometryModel`: ``odom`` integrates the wheels' travel as the encoders report it, each
  wheel off by a per-robot scale error (its effective radius is not the nominal 0.033 m) and by slip noise, so
  it drifts from the truth; a reset puts it back on the truth.
* battery: :mod:`sim.battery` (a Burger's 3S Li-Po draining with time and motor effort, ``drain`` times faster
  than the real pack) on ``battery_state`` with every scan (5 Hz); a reset does not recharge it.

Time: the simulation clock runs ``speed`` times faster than the wall clock (see :class:`SimClock`), so at
``--speed 1`` message stamps are ordinary epoch times. The command timeout and latency are simulated time too.
"""

from __future__ import annotations

import json
import logging
import math
import os
import threading
import time
import zlib
from collections import deque
from dataclasses import dataclass

import numpy as np
from pydantic import Field

from domain.config import FrozenConfig
from domain.geometry import Obstacles, wrap_angle
from domain.robot import clamp_twist
from domain.world import World
from sim import kinematics, lidar
from sim.battery import Battery, BatteryModel
from wire import codecs, keys
from wire.subscriber import decode_json, subscribe

log = logging.getLogger(__name__)

ODOM_HZ = 30.0
SCAN_HZ = 5.0
CMD_TIMEOUT = 0.5
HISTORY = 16  # physics ticks of pose history kept for the scan's sweep (0.5 s at 30 Hz; a sweep takes 0.2 s)
MAX_PENDING = 256  # commands waiting out their latency (about 5 s of a 50 Hz flood at 1 s latency)


class OdometryModel(FrozenConfig):
    """How the Burger's wheel odometry departs from the truth.

    ``turtlebot3_node`` integrates the wheel encoders with the nominal wheel radius (0.033 m) and separation
    (0.160 m). A real wheel's effective radius differs (tyre wear and compression, manufacturing), so each wheel's
    reported travel is off by a fixed factor; Borenstein & Feng's UMBmark (1996) puts such wheel-diameter errors
    of uncalibrated differential-drive robots at a fraction of a percent to about one percent, hence the default:
    each robot's two factors are drawn uniformly within +-``wheel_scale_error`` (per robot: from the seed and the
    namespace). Slip adds zero-mean noise of ``slip_noise`` times each wheel's travel in every physics tick (an
    estimate: no published figure for the Burger)."""

    wheel_scale_error: float = Field(0.0, ge=0, lt=0.5)  # max relative error of each wheel's reported travel
    slip_noise: float = Field(0.0, ge=0, lt=0.5)  # std of each wheel's relative travel error per physics tick (1/30 s)

    @classmethod
    def ideal(cls) -> OdometryModel:
        return cls()

    @classmethod
    def realistic(cls, wheel_scale_error: float = 0.01, slip_noise: float = 0.02) -> OdometryModel:
        return cls(wheel_scale_error=wheel_scale_error, slip_noise=slip_noise)

    @property
    def is_ideal(self) -> bool:
        return self.wheel_scale_error == 0 and self.slip_noise == 0


@dataclass
class RobotState:
    x: float
    y: float
    yaw: float
    v: float = 0.0
    w: float = 0.0
    halted: str = ""  # why it stopped until reset: "collision", "out_of_bounds"; "" while it may move


class SimClock:
    """Simulated time, running ``speed`` times faster than the wall clock.

    It equals the wall clock at ``ARENA_SIM_EPOCH`` (epoch seconds; default: when this process started), so
    several simulator processes given the same epoch (the camera and each robot, as ``arena demo`` does)
    share one simulated clock even when they start seconds apart at ``--speed`` above 1."""

    def __init__(self, speed: float = 1.0, epoch: float | None = None) -> None:
        if not speed > 0:
            raise ValueError(f"--speed must be > 0, got {speed}")
        self.speed = speed
        if epoch is None and os.environ.get("ARENA_SIM_EPOCH"):
            epoch = float(os.environ["ARENA_SIM_EPOCH"])
        wall, self._mono0 = time.time(), time.monotonic()
        self._epoch = wall if epoch is None else epoch
        self._sim0 = self._epoch + (wall - self._epoch) * speed  # simulated time now

    def now(self) -> float:
        return self._sim0 + (time.monotonic() - self._mono0) * self.speed

    def sleep_until(self, t_sim: float) -> None:
        delay = (t_sim - self.now()) / self.speed
        if delay > 0:
            time.sleep(delay)


class VirtualRobot:
    """Physics, sensors and the Zenoh interface of one simulated robot.

    ``realism``, ``scanner`` and ``odometry`` default to the realistic models (:meth:`Realism.realistic`,
    :meth:`LidarModel.realistic` with the LDS-01 driver, :meth:`OdometryModel.realistic`); pass
    ``Realism()``, ``LidarModel.ideal()`` and ``OdometryModel.ideal()`` for the paper's simulator."""

    def __init__(self, world: World, session, namespace: str = "", *, speed: float = 1.0, seed: int = 0,
                 realism: kinematics.Realism | None = None, scanner: lidar.LidarModel | None = None,
                 odometry: OdometryModel | None = None, spawn: tuple[float, float, float] | None = None,
                 battery: BatteryModel | None = None) -> None:
        self.world, self.ns = world, keys.check_namespace(namespace)
        self.session, self.clock = session, SimClock(speed)
        self.realism = kinematics.Realism.realistic() if realism is None else realism
        self.scanner = lidar.LidarModel.realistic() if scanner is None else scanner
        self.odometry = OdometryModel.realistic() if odometry is None else odometry
        motor, sensor, slip = np.random.SeedSequence(seed).spawn(3)
        self.rng = np.random.default_rng(sensor)  # lidar noise and dropouts
        self._motor_rng = np.random.default_rng(motor)
        self._slip_rng = np.random.default_rng(slip)
        # each robot's wheels: its own scale errors (right, left), from the seed and its namespace
        calibration = np.random.default_rng([seed, zlib.crc32(self.ns.encode())])
        self.wheel_scale = 1.0 + calibration.uniform(-1, 1, 2) * self.odometry.wheel_scale_error
        self.drive = kinematics.Drive(1, self.realism, dt=1.0 / ODOM_HZ)
        self.battery = Battery(battery or BatteryModel())
        self.obstacles = Obstacles.of(world)
        self.spawn = spawn or (world.spawn.x, world.spawn.y, world.spawn.yaw)
        # load the compiled ray caster (sim.step_kernel) now, not in the real-time loop's first scan
        lidar.sense(self.obstacles, np.array([self.spawn]), self.scanner)
        self.state = RobotState(*self.spawn)  # the truth
        self.odom = RobotState(*self.spawn)  # what the wheel encoders make of it
        self._history: deque[tuple[float, float, float, float]] = deque(maxlen=HISTORY)  # (t, x, y, yaw) truth
        self._lock = threading.Lock()
        self._pending: deque[tuple[float, tuple[float, float]]] = deque(maxlen=MAX_PENDING)  # (effect time, twist)
        self._cmd = (0.0, 0.0)  # the command in force
        self._cmd_time = -math.inf  # when it took effect
        self.commands_received = 0
        self._commanded = False  # were commands fresh at the last step (to report the timeout once)
        self._pub_scan = session.declare_publisher(keys.scan(self.ns))
        self._pub_odom = session.declare_publisher(keys.odom(self.ns))
        self._pub_truth = session.declare_publisher(keys.sim_truth(self.ns))
        self._pub_event = session.declare_publisher(keys.sim_event(self.ns))
        self._pub_battery = session.declare_publisher(keys.battery_state(self.ns))
        self._subs = [subscribe(session, keys.cmd_vel(self.ns), codecs.decode_twist, self._on_cmd)]
        self._reset_q = session.declare_queryable(keys.sim_reset(self.ns), self._on_reset)
        self._alive = session.liveliness().declare_token(keys.robot_alive(self.ns))

    # --- inputs ---------------------------------------------------------------------------------------
    def _on_cmd(self, _key: str, twist: tuple[float, float]) -> None:
        with self._lock:
            self._pending.append((self.clock.now() + self.realism.latency, clamp_twist(*twist)))
            self.commands_received += 1

    def _on_reset(self, query) -> None:
        try:
            raw = query.payload.to_bytes() if query.payload is not None else b""
            req = decode_json(raw) if raw.strip() else {}
            if not isinstance(req, dict):
                raise ValueError("expected a JSON object")
            pose = (float(req.get("x", self.spawn[0])), float(req.get("y", self.spawn[1])),
                    float(req.get("yaw", self.spawn[2])))
            if not all(math.isfinite(p) for p in pose):
                raise ValueError("pose must be finite")
            if not self.world.bounds.contains(pose[0], pose[1]):
                raise ValueError(f"pose {pose[:2]} is outside the arena")
            if self.obstacles.clearance(np.array([pose[:2]]))[0] < kinematics.ROBOT_RADIUS:
                raise ValueError(f"pose {pose[:2]} is inside or touching an obstacle")
            self.reset(pose)
            query.reply(keys.sim_reset(self.ns), json.dumps({"ok": True, "pose": list(pose)}))
        except Exception as exc:  # a bad request is answered, never fatal
            query.reply(keys.sim_reset(self.ns), json.dumps({"ok": False, "error": str(exc)}))

    def reset(self, pose: tuple[float, float, float]) -> None:
        """Put the robot (truth and odometry) at ``pose``, at rest, with no command in force or pending."""
        with self._lock:
            self.state = RobotState(*pose)
            self.odom = RobotState(*pose)
            self._history.clear()
            self._pending.clear()
            self._cmd, self._cmd_time = (0.0, 0.0), -math.inf
            self.drive.stop([0])
        self._event("reset", pose=list(pose))

    def _event(self, kind: str, **fields) -> None:
        self._pub_event.put(json.dumps({"type": kind, "t": self.clock.now(), **fields}))

    # --- physics and sensors --------------------------------------------------------------------------
    def _segments(self, t0: float, t1: float) -> list[tuple[float, float, tuple[float, float], float]]:
        """The tick (t0, t1] cut where queued commands take effect: [(start, end, command, effect time)].
        Call with the lock held."""
        out = []
        start = t0
        while self._pending and self._pending[0][0] <= t1:
            effect, twist = self._pending.popleft()
            if effect > start:
                out.append((start, effect, self._cmd, self._cmd_time))
                start = effect
            self._cmd, self._cmd_time = twist, effect
        out.append((start, t1, self._cmd, self._cmd_time))
        return out

    def _apply(self, command: tuple[float, float], dt: float) -> tuple[float, float]:
        """Applied (v, w) over ``dt`` seconds for a command (the firmware, acceleration limit, motor noise)."""
        drive = self.drive
        drive.dt = dt  # the acceleration limit over this span
        noise = None
        if drive.noise_channels:
            at_rest = command == (0.0, 0.0) and not np.any(drive.velocity)
            noise = (np.zeros((1, drive.noise_channels)) if at_rest  # stopped motors do not jitter
                     else self._motor_rng.standard_normal((1, drive.noise_channels)))
        v, w = drive.apply(np.array([command[0]], dtype=float), np.array([command[1]], dtype=float), noise)
        return float(v[0]), float(w[0])

    def _odometry(self, pose: tuple[float, float, float], v: float, w: float,
                  dt: float) -> tuple[float, float, float, float, float]:
        """Odometry pose and twist after the wheels drove (v, w) for ``dt``, as the encoders report it."""
        half = w * self.realism.wheel_separation / 2
        travel = np.array([v + half, v - half]) * dt * self.wheel_scale  # right, left
        if self.odometry.slip_noise and np.any(travel):
            travel = travel * (1.0 + self.odometry.slip_noise * self._slip_rng.standard_normal(2))
        v_o = float(travel.sum() / 2 / dt)
        w_o = float((travel[0] - travel[1]) / self.realism.wheel_separation / dt)
        x, y, yaw = kinematics.integrate(np.array(pose), v_o, w_o, dt)
        return float(x), float(y), float(yaw), v_o, w_o

    def step(self, t: float, dt: float) -> None:
        """Advance the physics by ``dt`` simulated seconds, ending at time ``t``."""
        events = []
        with self._lock:
            s, o = self.state, self.odom
            fresh = False
            for start, end, command, since in self._segments(t - dt, t):
                span = end - start
                if span <= 0:
                    continue
                fresh = end - since <= CMD_TIMEOUT
                v_cmd, w_cmd = command if (fresh and not s.halted) else (0.0, 0.0)
                v, w = self._apply((v_cmd, w_cmd), span)
                if s.halted:
                    continue
                x, y, yaw = kinematics.integrate(np.array([s.x, s.y, s.yaw]), v, w, span)
                clearance = float(self.obstacles.clearance(np.array([[x, y]]))[0])
                halt = ("collision" if clearance < kinematics.ROBOT_RADIUS
                        else "out_of_bounds" if not self.world.bounds.contains(x, y) else "")
                if halt:
                    s = RobotState(s.x, s.y, s.yaw, 0.0, 0.0, halted=halt)
                    o = RobotState(o.x, o.y, o.yaw, 0.0, 0.0)
                    self.drive.stop([0])
                    detail = {"clearance": clearance} if halt == "collision" else {"left_at": [float(x), float(y)]}
                    events.append((halt, {"pose": [s.x, s.y, s.yaw], **detail}))
                    continue
                s = RobotState(float(x), float(y), float(yaw), v, w)
                o = (RobotState(s.x, s.y, s.yaw, v, w) if self.odometry.is_ideal  # exact: the truth itself
                     else RobotState(*self._odometry((o.x, o.y, o.yaw), v, w, span)))
            self.state, self.odom = s, o
            self.battery.step(dt, s.v, s.w, self.realism.wheel_separation)
            if not self._history or t > self._history[-1][0]:
                self._history.append((t, s.x, s.y, s.yaw))
        if self._commanded and not fresh:
            print(f"no command for {CMD_TIMEOUT} s: stopping", flush=True)
            events.append(("command_timeout", {}))
        self._commanded = fresh
        for kind, fields in events:
            self._event(kind, **fields)

    def publish_odom(self, t: float) -> None:
        """``odom`` (the wheel odometry) and the truth on ``arena/NS/sim/truth``."""
        with self._lock:
            s, o = self.state, self.odom
        self._pub_odom.put(codecs.encode_odom(o.x, o.y, o.yaw, o.v, o.w, t))
        self._pub_truth.put(codecs.encode_odom(s.x, s.y, s.yaw, s.v, s.w, t, frame_id="map"))

    def publish_battery(self, t: float) -> None:
        with self._lock:
            b = self.battery
            voltage, charge, current = b.voltage(), b.charge, b.current
        self._pub_battery.put(codecs.encode_battery(voltage, t, percentage=charge, current=-current,
                                                    design_capacity=b.model.capacity_ah))

    def beam_poses(self, t: float) -> np.ndarray:
        """True poses at each beam's measurement time for a scan ending at ``t``: (n_beams, 3), interpolated in
        the tick history (before the history starts, e.g. just after a reset, its first pose); (3,) for a
        scanner without a sweep."""
        with self._lock:
            history = list(self._history)
            s = self.state
        if self.scanner.sweep_time <= 0 or len(history) < 2:
            return np.array([s.x, s.y, s.yaw])
        ts, xs, ys, yaws = (np.array(c) for c in zip(*history))
        times = t - self.scanner.beam_lags()
        yaw = np.interp(times, ts, np.unwrap(yaws))
        return np.column_stack([np.interp(times, ts, xs), np.interp(times, ts, ys), wrap_angle(yaw)])

    def publish_scan(self, t: float) -> None:
        model = self.scanner
        poses = self.beam_poses(t)
        noise = (self.rng.standard_normal((1, model.n_beams, model.noise_channels), dtype=np.float32)
                 if model.noise_channels else None)
        ranges = lidar.sense(self.obstacles, poses[None], model, None, noise)[0]
        self._pub_scan.put(codecs.encode_scan(ranges, t, range_min=model.range_min, range_max=model.range_max,
                                              scan_time=1.0 / SCAN_HZ))

    def pose(self) -> tuple[float, float, float]:
        """The true pose."""
        s = self.state
        return s.x, s.y, s.yaw

    def run(self, shutdown, on_tick=None) -> None:
        """Fixed-rate loop at the odometry rate; a scan every sixth tick (5 Hz)."""
        dt = 1.0 / ODOM_HZ
        per_scan = round(ODOM_HZ / SCAN_HZ)
        t = self.clock.now()
        tick = 0
        while not shutdown.requested:
            t += dt
            self.clock.sleep_until(t)
            self.step(t, dt)
            self.publish_odom(t)
            if tick % per_scan == 0:
                self.publish_scan(t)
                self.publish_battery(t)
            if on_tick:
                on_tick(t)
            tick += 1
            if self.clock.now() - t > 1.0:  # fell behind (machine too slow for --speed): don't spiral
                t = self.clock.now()

    def close(self) -> None:
        with self._lock:
            self._pending.clear()
            self._cmd, self._cmd_time = (0.0, 0.0), -math.inf
        self._alive.undeclare()
        self._reset_q.undeclare()
        for sub in self._subs:
            sub.undeclare()
