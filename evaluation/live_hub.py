"""Live streams for the dashboard: every robot's pose and trail, its trial, agent, tracker and scan, as SSE
(the routes: :mod:`evaluation.api.live`).

The runner feeds a :class:`LiveHub` from its Zenoh callbacks; the hub keeps only the latest value of each
channel per robot, plus the running (or last) trial's trail, for at most ``max_robots`` robots (the least
recently heard one is forgotten first), so neither the snapshot nor a new stream grows without bound. Each
browser connection polls the hub at its own rate (at most ``max_rate``, 15 Hz by default) and gets what
changed since its last tick, so a slow client never queues data and a fast robot is thinned per client, not
for everyone.

``GET /api/live/stream`` events (JSON data; ``id`` is ``EPOCH-SEQ``, the hub's position):

- ``trial`` {ns, trial_id, session_id, goal, timeout, elapsed, state, outcome, reason, ...}: on changes.
  A new ``trial_id`` means a new trail.
- ``trail`` {ns, trial_id, points: [[t, x, y, yaw], ...], complete}: sent on connect. ``complete`` replaces
  the client's trail; otherwise the points are the ones stored since the client's ``Last-Event-ID``, so a
  reconnecting client loses no part of the trail.
- ``pose`` {ns, t, x, y, yaw, source, trial_id, elapsed, goal_distance}: the latest pose; while a trial runs
  (``trial_id`` set), append it to the trail.
- ``battery`` {ns, t, voltage, mean, percentage, current, level (ok | warn | pause), warn_voltage,
  pause_voltage}: the robot's ``battery_state`` (``mean``: over the last second, what the thresholds judge).
- ``return`` {ns, state (driving | arrived | stopped), why, distance, heading_error_deg, elapsed, route,
  controller}: the robot's drive back to the start, on changes.
- ``agent`` {ns, alive, status}, ``tracker`` {ns, status}, ``scan`` {ns, t, angle_min, angle_increment,
  ranges} (decimated, with ``?scan=true`` only).
- ``camera`` {key, t, frames, recording} (with ``?camera=true`` only): once on connect (``t`` null while no frame
  came yet), then when a new frame came, at most :data:`CAMERA_RATE` a second per client. The frame itself is
  ``GET /api/live/camera`` (the newest, decoded once whoever asks), so a browser fetches the next image only when
  it has drawn the last; the tracker's detections to draw on it travel in ``tracker`` (``status.corners``).
"""

from __future__ import annotations

import asyncio
import math
import secrets
import threading
import time
from collections import deque
from collections.abc import AsyncIterator
from typing import Any

from sse_starlette import JSONServerSentEvent

from domain.json_safe import finite
from evaluation.camera import image_of
from evaluation.namespaces import LruMap
from wire.codecs import Scan

STATE_CHANNELS = ("trial", "pose", "agent", "tracker", "battery", "return")  # sent in this order, trail replay after "trial"
CAMERA_RATE = 10.0  # most camera events (so frames fetched) per client and second


class _Robot:
    def __init__(self, trail_limit: int) -> None:
        self.channels: dict[str, tuple[int, dict[str, Any]]] = {}  # channel -> (seq, data)
        self.trail: deque[tuple[int, float, float, float, float]] = deque(maxlen=trail_limit)  # seq, t, x, y, yaw
        self.trail_trial: int | None = None
        self.trail_since = 0  # seq at which the trail was started


class LiveHub:
    def __init__(self, max_rate: float = 15.0, scan_beams: int = 90, trail_limit: int = 20_000,
                 max_robots: int = 64, camera: str | None = None, recording: float | None = None) -> None:
        if not (max_rate > 0 and scan_beams >= 1 and trail_limit >= 1):
            raise ValueError(f"invalid live settings: max_rate={max_rate}, scan_beams={scan_beams}, "
                             f"trail_limit={trail_limit}")
        self.max_rate, self.scan_beams, self.trail_limit = max_rate, scan_beams, trail_limit
        self.epoch = secrets.token_hex(4)  # ids of another run of the service are not positions in this one
        self.closed = False
        self._lock = threading.Lock()
        self._seq = 0
        self._robots: LruMap[_Robot] = LruMap(max_robots)
        self.camera_key, self.recording = camera, recording  # the camera's key; frames/s each trial records
        self._frame: tuple[int, float, bytes, float] | None = None  # newest camera frame: seq, t, raw, received
        self._frames = 0
        self._image: tuple[int, tuple[bytes, str, float]] | None = None  # the newest frame decoded, by seq

    # --- feeding (any thread) -------------------------------------------------------------------------

    def _robot(self, ns: str) -> _Robot:
        return self._robots.touch(ns, lambda: _Robot(self.trail_limit))[0]

    def forget(self, ns: str) -> None:
        """The runner forgot this robot: so does the live view."""
        with self._lock:
            self._robots.pop(ns, None)

    def _set(self, ns: str, channel: str, data: dict[str, Any]) -> tuple[_Robot, int]:
        """Store a channel's new value; the caller holds the lock."""
        robot = self._robot(ns)
        self._seq += 1
        robot.channels[channel] = (self._seq, {"ns": ns, **data})
        return robot, self._seq

    def pose(self, ns: str, source: str, t: float, x: float, y: float, yaw: float,
             trial: dict[str, Any] | None = None) -> None:
        """The robot's followed pose; ``trial`` ({trial_id, elapsed, goal_distance}) of the running trial
        travels with it, and the pose extends that trial's trail."""
        data = {"t": t, "x": round(x, 4), "y": round(y, 4), "yaw": round(yaw, 4), "source": source,
                "trial_id": None, "elapsed": None, **(trial or {})}
        with self._lock:
            robot, seq = self._set(ns, "pose", data)
            if trial and trial["trial_id"] == robot.trail_trial:
                robot.trail.append((seq, t, data["x"], data["y"], data["yaw"]))

    def trial(self, ns: str, status: dict[str, Any]) -> None:
        """The robot's trial status; a new trial id starts a new trail."""
        with self._lock:
            robot, seq = self._set(ns, "trial", finite(status))
            if status.get("trial_id") != robot.trail_trial:
                robot.trail.clear()
                robot.trail_trial, robot.trail_since = status.get("trial_id"), seq

    def agent(self, ns: str, *, alive: bool | None = None, status: dict[str, Any] | None = None) -> None:
        with self._lock:
            old = self._robot(ns).channels.get("agent", (0, {}))[1]
            self._set(ns, "agent", {"alive": old.get("alive") if alive is None else alive,
                                    "status": old.get("status") if status is None else finite(status)})

    def tracker(self, ns: str, status: dict[str, Any]) -> None:
        with self._lock:
            self._set(ns, "tracker", {"status": finite(status)})

    def battery(self, ns: str, status: dict[str, Any]) -> None:
        with self._lock:
            self._set(ns, "battery", finite(status))

    def returning(self, ns: str, status: dict[str, Any]) -> None:
        """The robot's drive back to the start (:meth:`evaluation.return_drive.ReturnTrip.status`)."""
        with self._lock:
            self._set(ns, "return", finite(status))

    def scan(self, ns: str, scan: Scan) -> None:
        step = max(1, math.ceil(len(scan.ranges) / self.scan_beams))
        ranges = [finite(round(float(r), 3)) for r in scan.ranges[::step]]
        data = {"t": scan.t, "angle_min": scan.angle_min, "angle_increment": scan.angle_increment * step,
                "ranges": ranges}
        with self._lock:
            self._set(ns, "scan", data)

    def camera(self, raw: bytes, t: float) -> None:
        """The camera's newest frame, kept as received (decoded only when a client asks for it)."""
        with self._lock:
            self._seq += 1
            self._frames += 1
            self._frame = (self._seq, t, raw, time.monotonic())

    def close(self) -> None:
        self.closed = True

    # --- reading ----------------------------------------------------------------------------------------

    def event_id(self, seq: int) -> str:
        return f"{self.epoch}-{seq}"

    def position(self, last_event_id: str | None) -> int | None:
        """The hub position a client's ``Last-Event-ID`` names; None if it is not one of this hub's."""
        epoch, _, seq = (last_event_id or "").partition("-")
        return int(seq) if epoch == self.epoch and seq.isdigit() else None

    def collect(self, robots: set[str] | None, seen: dict[tuple[str, str], int], scans: bool,
                replay_after: int | None = None, replay: bool = False) -> tuple[int, list[tuple[str, dict]]]:
        """What changed since ``seen`` (updated in place), as (event type, data), and the hub position.
        With ``replay`` the trails come too: the points after ``replay_after``, or all when None."""
        channels = STATE_CHANNELS + (("scan",) if scans else ())
        out: list[tuple[str, dict]] = []
        with self._lock:
            for ns, robot in self._robots.items():
                if robots is not None and ns not in robots:
                    continue
                for channel in channels:
                    seq, data = robot.channels.get(channel, (0, None))
                    if data is not None and seq > seen.get((ns, channel), 0):
                        seen[(ns, channel)] = seq
                        out.append((channel, data))
                    if channel == "trial" and replay and robot.trail_trial is not None:
                        out.append(("trail", self._trail(ns, robot, replay_after)))
            return self._seq, out

    @staticmethod
    def _trail(ns: str, robot: _Robot, after: int | None) -> dict[str, Any]:
        complete = after is None or robot.trail_since > after
        points = [[t, x, y, yaw] for seq, t, x, y, yaw in robot.trail if complete or seq > after]
        return {"ns": ns, "trial_id": robot.trail_trial, "points": points, "complete": complete}

    def state(self, robots: set[str] | None = None) -> dict[str, Any]:
        """The latest value of every channel of every robot (for clients that poll), and the camera's."""
        with self._lock:
            camera = self._camera_status()
            if self._frame is not None:
                camera["age_s"] = round(time.monotonic() - self._frame[3], 3)
            return {"epoch": self.epoch, "position": self._seq, "camera": camera, "robots": {
                ns: {channel: data for channel, (_, data) in robot.channels.items()}
                for ns, robot in self._robots.items() if robots is None or ns in robots}}

    def _camera_status(self) -> dict[str, Any]:
        """The caller holds the lock."""
        return {"key": self.camera_key, "t": self._frame[1] if self._frame else None, "frames": self._frames,
                "recording": self.recording}

    def camera_seq(self) -> int:
        with self._lock:
            return self._frame[0] if self._frame else 0

    def camera_event(self) -> dict[str, Any]:
        with self._lock:
            return self._camera_status()

    def camera_image(self) -> tuple[bytes, str, float] | None:
        """The newest frame as (image bytes, media type, capture time); None before the first. Raises
        :class:`wire.codecs.DecodeError` when it is not a JPEG or PNG CompressedImage."""
        with self._lock:
            frame, cached = self._frame, self._image
        if frame is None:
            return None
        if cached is not None and cached[0] == frame[0]:
            return cached[1]
        image = image_of(frame[2])
        with self._lock:
            self._image = (frame[0], image)
        return image

    async def events(self, robots: set[str] | None, rate: float, scans: bool,
                     last_event_id: str | None, camera: bool = False) -> AsyncIterator[JSONServerSentEvent]:
        """One client's stream: current state and trail replay first, then changes at ``rate`` Hz; with
        ``camera`` the camera's status first and on new frames, at most :data:`CAMERA_RATE` Hz."""
        period = 1.0 / min(rate, self.max_rate)
        seen: dict[tuple[str, str], int] = {}
        replay, after = True, self.position(last_event_id)
        camera_seen, camera_sent = -1, -math.inf
        while not self.closed:
            position, changes = self.collect(robots, seen, scans, after, replay)
            if camera and self.camera_key is not None and time.monotonic() - camera_sent >= 1 / CAMERA_RATE:
                seq = self.camera_seq()
                if seq != camera_seen:
                    camera_seen, camera_sent = seq, time.monotonic()
                    changes.append(("camera", self.camera_event()))
            event_id = self.event_id(position)
            for kind, data in changes:
                yield JSONServerSentEvent(data, event=kind, id=event_id)
            replay = False
            await asyncio.sleep(period)

