"""A scripted robot + agent for the runner tests, on its own Zenoh session: it publishes poses (tracked_pose
and odom) and scans on a clock that runs ``speed`` times faster than the wall clock, drives toward the goal
it is sent (publishing a cmd_vel per step, as an agent does), obeys {"command": "stop"}, answers the sim
reset queryable (with a reset event, as the virtual robot does) and holds an agent liveliness token.
``behaviour`` picks how the trial goes wrong.
Its cmd_vel says what it does: forward (0.15 m/s) while it drives or pushes, zero while it stands.
With ``camera`` it also plays the overhead camera: a small JPEG frame on ``camera/image_raw/compressed`` every step,
stamped on its clock (``frames``: stamp -> payload sent)."""

from __future__ import annotations

import json
import math
import threading
import time

import cv2
import numpy as np

from domain.robot import FOOTPRINT_RADIUS
from domain.world import World
from sim import lidar
from wire import codecs, keys
from wire.session import open_session
from wire.subscriber import decode_json, subscribe

RATE_HZ = 50.0  # wall-clock steps per second
LDS01_DRIVER = lidar.LidarModel(noise_sigma=0.0, driver="lds01")  # 0.0 for no return and under 0.12 m
CAMERA_JPEGS = [cv2.imencode(".jpg", np.full((120, 160, 3), 20 * k, np.uint8))[1].tobytes() for k in range(10)]


class ScriptedRobot:
    """``behaviour``: drive (to the goal), away (out of the arena), stay (until the timeout), crash (a scan
    range of 0.1 m after ``after`` steps, from a scanner whose range_min is 0.05 m), vanish (liveliness token
    gone after ``after`` steps), lose (tracker status lost after ``after`` steps), mute (no more poses after
    ``after`` steps), hiccup (no poses for the ``hiccup`` steps after ``after``, standing still as an agent
    holds on a stale pose, then on to the goal), wall (straight ahead along its heading, whatever the goal,
    until its footprint touches an obstacle of ``real_world``; there it stands, still commanding forward, as
    the virtual robot does). The wall robot publishes LDS-01 scans of ``real_world`` as the driver does: 0.0 under 0.12 m."""

    def __init__(self, ns: str, behaviour: str = "drive", *, speed: float = 5.0, velocity: float = 0.5,
                 start: tuple[float, float, float] = (0.0, 0.0, 0.0), after: int = 5,
                 real_world: World | None = None, hiccup: int = 0, camera: bool = False) -> None:
        self.ns, self.behaviour, self.speed, self.velocity, self.after = ns, behaviour, speed, velocity, after
        self.hiccup = hiccup
        if behaviour == "wall" and real_world is None:
            raise ValueError("the wall robot needs the real_world it drives in")
        self.real_world = real_world
        self.touched_at: float | None = None  # stamp at which the wall robot's footprint touched an obstacle
        self.x, self.y, self.yaw = start
        self.t = time.time()
        self.goal: tuple[float, float] | None = None
        self.steps = 0  # steps driven toward the current goal
        self.commands = 0  # cmd_vel published
        self.stops = 0  # stop commands received
        self.resets: list[dict] = []
        self.published: dict[str, list[float]] = {"tracker": [], "odom": []}  # stamps
        self.camera = camera
        self.frames: dict[float, bytes] = {}  # camera frames sent: stamp -> CompressedImage CDR
        self._lock = threading.Lock()
        self._quit = threading.Event()
        s = self.session = open_session()
        self._token = s.liveliness().declare_token(keys.agent_alive(ns))
        self._subs = [subscribe(s, keys.goal_pose(ns), codecs.decode_pose_stamped, self._on_goal),
                      subscribe(s, keys.agent_control(ns), decode_json, self._on_control),
                      s.declare_queryable(keys.sim_reset(ns), self._on_reset)]
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _on_goal(self, _key, goal: codecs.Pose2DStamped) -> None:
        with self._lock:
            self.goal, self.steps = (goal.x, goal.y), 0

    def _on_control(self, _key, command: dict) -> None:
        if command == {"command": "stop"}:
            with self._lock:
                self.goal = None
                self.stops += 1

    def _on_reset(self, query) -> None:
        pose = json.loads(query.payload.to_bytes())
        with self._lock:
            self.x, self.y, self.yaw = pose["x"], pose["y"], pose["yaw"]
            self.resets.append(pose)
            event = {"type": "reset", "t": self.t, "pose": [self.x, self.y, self.yaw]}
        self.session.put(keys.sim_event(self.ns), json.dumps(event))
        query.reply(keys.sim_reset(self.ns), json.dumps({"ok": True, "pose": [pose["x"], pose["y"], pose["yaw"]]}))

    def _step(self, dt: float) -> list[tuple[str, bytes]]:
        """Advance one step; what to publish."""
        out = []
        with self._lock:
            self.t += dt
            driving = self.goal is not None
            if driving:
                self.steps += 1
                gx, gy = self.goal if self.behaviour != "away" else (self.x + 10.0, self.y)
                muted = self.behaviour == "hiccup" and self.after < self.steps <= self.after + self.hiccup
                moving = self.behaviour in ("drive", "away", "wall") or (self.behaviour == "hiccup" and not muted)
                if self.behaviour == "wall":
                    self._push(dt)
                elif moving:
                    self.yaw = math.atan2(gy - self.y, gx - self.x)
                    step = min(self.velocity * dt, math.hypot(gx - self.x, gy - self.y))
                    self.x, self.y = self.x + step * math.cos(self.yaw), self.y + step * math.sin(self.yaw)
                out.append((keys.cmd_vel(self.ns), codecs.encode_twist(0.15 if moving else 0.0, 0.0)))
                self.commands += 1
            late = driving and self.steps > self.after
            hiccup = self.behaviour == "hiccup" and driving and self.after < self.steps <= self.after + self.hiccup
            if not (self.behaviour == "mute" and late) and not hiccup:
                out.append((keys.tracked_pose(self.ns), codecs.encode_pose_stamped(self.x, self.y, self.yaw, self.t)))
                out.append((keys.odom(self.ns), codecs.encode_odom(self.x, self.y, self.yaw, 0.15, 0.0, self.t)))
                self.published["tracker"].append(self.t)
                self.published["odom"].append(self.t)
            if self.behaviour == "wall":
                ranges = lidar.scan(self.real_world, np.array([self.x, self.y, self.yaw]), None, LDS01_DRIVER)
                out.append((keys.scan(self.ns), codecs.encode_scan(ranges, self.t)))
            elif self.behaviour == "crash":
                near = 0.1 if late else 1.0
                out.append((keys.scan(self.ns), codecs.encode_scan(np.full(360, near, dtype=np.float32), self.t,
                                                                   range_min=0.05)))
            else:
                out.append((keys.scan(self.ns), codecs.encode_scan(np.full(360, 1.0, dtype=np.float32), self.t)))
            if self.camera:
                out.append((keys.camera_image(), self._frame()))
            if self.behaviour == "lose" and late:
                out.append((keys.tracker_status(self.ns), json.dumps({"state": "lost"}).encode()))
            if self.behaviour == "vanish" and late and self._token is not None:
                self._token.undeclare()
                self._token = None
        return out

    def _frame(self) -> bytes:
        """One of 10 small JPEGs as a CompressedImage stamped now (stamps tell the frames apart)."""
        payload = codecs.encode_compressed_image(CAMERA_JPEGS[len(self.frames) % len(CAMERA_JPEGS)], self.t)
        self.frames[codecs.header_stamp(payload)] = payload
        return payload

    def _push(self, dt: float) -> None:
        """The wall robot: one step straight ahead, ending where its footprint touches an obstacle if it
        would reach one (the contact point found by bisection along the step)."""
        c, s = math.cos(self.yaw), math.sin(self.yaw)

        def free(d: float) -> bool:
            return self.real_world.clearance(self.x + d * c, self.y + d * s) >= FOOTPRINT_RADIUS

        step = self.velocity * dt
        if not free(step):
            lo, hi = 0.0, step
            for _ in range(40):
                lo, hi = ((lo + hi) / 2, hi) if free((lo + hi) / 2) else (lo, (lo + hi) / 2)
            step = lo
            if self.touched_at is None:
                self.touched_at = self.t
        self.x, self.y = self.x + step * c, self.y + step * s

    def _run(self) -> None:
        while not self._quit.wait(1.0 / RATE_HZ):
            for key, payload in self._step(self.speed / RATE_HZ):
                self.session.put(key, payload)

    def close(self) -> None:
        self._quit.set()
        self._thread.join()
        self.session.close()
