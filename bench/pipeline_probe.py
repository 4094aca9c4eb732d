"""The benchmark's end of the Zenoh mesh for ``bench/pipeline.py``: what it publishes, what it timestamps, the
count of frames that gave no pose, by cause, and the percentiles both modes report.

Run as a script, it is the floor's second process: it answers every empty ping with an empty pong.
"""

from __future__ import annotations

import json
import sys
import threading
import time
from collections import deque
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import psutil

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from wire import codecs, keys  # noqa: E402
from wire.session import open_session  # noqa: E402

NS = "tb3_1"
PING, PONG = "arena/bench/ping", "arena/bench/pong"
GOAL = (0.0, 0.0)  # the centre of the robot's circle: never reached, so the agent keeps driving


def echo() -> int:
    """The floor's second process: answer every ping with an empty pong."""
    from wire.lifecycle import Shutdown

    shutdown = Shutdown()
    session = open_session()
    pong = session.declare_publisher(PONG)
    sub = session.declare_subscriber(PING, lambda _s: pong.put(b""))
    print("echo ready", flush=True)
    shutdown.wait()
    sub.undeclare()
    session.close()
    return 0


class Probe:
    """This process's end of the mesh: publishes frames, goal, scans and pings; timestamps what comes back."""

    def __init__(self, session, scans: np.ndarray) -> None:
        self.scans, self.lock = scans, threading.Lock()
        self.frame_pub = session.declare_publisher(keys.camera_image())
        self.scan_pub = session.declare_publisher(keys.scan(NS))
        self.goal_pub = session.declare_publisher(keys.goal_pose(NS))
        self.ping_pub = session.declare_publisher(PING)
        self.by_stamp: dict[int, int] = {}  # capture time in ms -> frame index
        self.stamps: dict[int, float] = {}  # frame index -> capture time
        self.sent: dict[int, float] = {}
        self.posed: dict[int, float] = {}
        self.pose_stamps: list[float] = []
        self.scanned: dict[int, float] = {}
        self.commanded: dict[int, tuple[float, float]] = {}  # frame -> (time, linear velocity)
        self.awaiting: deque[int] = deque()  # frames whose scans wait for their cmd_vel, oldest first
        self.pong = threading.Event()
        self.status: dict[str, dict] = {}
        self.tracker_statuses: list[dict] = []  # every one, for the frame count
        self._subs = [
            session.declare_subscriber(keys.tracked_pose(NS), self._on_pose),
            session.declare_subscriber(keys.cmd_vel(NS), self._on_cmd),
            session.declare_subscriber(PONG, lambda _s: self.pong.set()),
            session.declare_subscriber(keys.tracker_status(NS), lambda s: self._on_status("tracker", s)),
            session.declare_subscriber(keys.agent_status(NS), lambda s: self._on_status("agent", s)),
        ]

    def send_frame(self, i: int, jpeg: bytes) -> None:
        stamp = time.time()
        payload = codecs.encode_compressed_image(jpeg, stamp)
        with self.lock:
            self.by_stamp[round(stamp * 1e3)] = i
            self.stamps[i] = stamp
            self.sent[i] = time.perf_counter()
        self.frame_pub.put(payload)

    def send_goal(self) -> None:
        self.goal_pub.put(codecs.encode_pose_stamped(*GOAL, 0.0, time.time(), "map"))

    def ping(self, timeout: float) -> float | None:
        """One empty round trip through the echo process, s (None if no pong within ``timeout``)."""
        self.pong.clear()
        start = time.perf_counter()
        self.ping_pub.put(b"")
        return time.perf_counter() - start if self.pong.wait(timeout) else None

    def _on_pose(self, sample) -> None:
        now = time.perf_counter()
        pose = codecs.decode_pose_stamped(bytes(sample.payload.to_bytes()))
        key = round(pose.t * 1e3)
        with self.lock:
            self.pose_stamps.append(pose.t)
            i = next((self.by_stamp[k] for k in (key, key - 1, key + 1) if k in self.by_stamp), None)
            if i is None or i in self.posed:
                return
            self.posed[i] = now
            self.awaiting.append(i)
            payload = codecs.encode_scan(self.scans[i], pose.t)
            self.scanned[i] = time.perf_counter()
        self.scan_pub.put(payload)

    def _on_cmd(self, sample) -> None:
        now = time.perf_counter()
        linear, _ = codecs.decode_twist(bytes(sample.payload.to_bytes()))
        with self.lock:
            if self.awaiting:  # one command per scan, in order (a watchdog command between scans finds none)
                self.commanded[self.awaiting.popleft()] = (now, linear)

    def _on_status(self, part: str, sample) -> None:
        self.status[part] = json.loads(bytes(sample.payload.to_bytes()))
        if part == "tracker":
            self.tracker_statuses.append(self.status[part])

    def close(self) -> None:
        for sub in self._subs:
            sub.undeclare()


def stats(seconds: list[float]) -> tuple[str, str, str, int]:
    """Median, p95 and p99 in ms (two decimals) and n."""
    ms = np.asarray(seconds) * 1e3
    if not len(ms):
        return "-", "-", "-", 0
    return (*(f"{v:.2f}" for v in np.percentile(ms, [50, 95, 99])), len(ms))


def p95_ms(seconds: list[float]) -> float:
    return float(np.percentile(np.asarray(seconds) * 1e3, 95)) if len(seconds) else float("inf")


def us(t: float) -> int:
    """A stamp as whole microseconds: the key frames and poses are matched on (a stamp's decoders may differ in
    the last bit)."""
    return round(t * 1e6)


@dataclass
class FrameCount:
    """The frames captured in a window and what became of each, from the tracker's own counters (its status:
    the source's ``frames``, ``dropped`` and ``faults``, the robot's ``frames_by_state``) between the status of
    the window's first frame and that of its last, so the window is exact to the frame."""

    published: int   # frames the camera published (the benchmark's own subscriber saw them)
    posed: int       # of them, frames whose tracked_pose the benchmark received
    dropped: int     # overwritten in the tracker's latest-only slot by a newer frame before it took them
    unreadable: int  # undecodable or of the wrong size
    lost: int        # processed with the robot lost: no pose by design
    coasting: int    # processed, the marker not measured in it: the predicted pose was published
    processed: int   # frames the pipeline ran on
    seconds: float   # capture time the window spans

    @property
    def without_pose(self) -> int:
        return self.published - self.posed

    @property
    def unexplained(self) -> int:
        """Frames without a pose and without a counted cause (transport, or a drop counted at the window's edge)."""
        return self.without_pose - self.dropped - self.unreadable - self.lost

    def describe(self) -> str:
        return (f"{self.published} frames captured in {self.seconds:.1f} s, {self.posed} gave a pose "
                f"({self.coasting} of them coasting: marker not measured, the predicted pose published); "
                f"{self.without_pose} without a pose: {self.dropped} dropped unread by the tracker because a newer "
                f"frame had arrived (its latest-only queue), {self.lost} with the robot lost (its marker not measured for "
                f"longer than the filter coasts), {self.unreadable} "
                f"unreadable, {self.unexplained} unexplained (the tracker's counters and the frames seen differ "
                f"by this much at the window's edges). The pipeline ran on {self.processed}. Out of view is no cause "
                f"here: the default camera's image holds the whole arena (`domain.camera.default_camera`).")


def count_frames(statuses: list[dict], frames: list[float], poses: list[float], start: float, end: float) -> FrameCount:
    """What became of the frames captured about [start, end] (stamps): those after the last frame before ``start``
    that a tracker status is about, up to the first such frame at or after ``end`` (else the last one)."""
    stamped = sorted((s for s in statuses if isinstance(s.get("stamp"), (int, float))), key=lambda s: s["stamp"])
    before = [s for s in stamped if s["stamp"] < start]
    if not before or stamped[-1] is before[-1]:
        raise RuntimeError("no tracker status before the measured window, or none after its start")
    s0 = before[-1]
    s1 = next((s for s in stamped if s["stamp"] >= end), stamped[-1])
    lo, hi = us(s0["stamp"]), us(s1["stamp"])
    published = {us(t) for t in frames if lo < us(t) <= hi}
    posed = published & {us(t) for t in poses}

    def counters(s: dict) -> dict[str, int]:
        source, states = s.get("source", {}), s.get("frames_by_state", {})
        return {"dropped": source.get("dropped", 0), "unreadable": sum(source.get("faults", {}).values()),
                "lost": states.get("lost", 0), "coasting": states.get("coasting", 0),
                "processed": sum(states.values())}

    c0, c1 = counters(s0), counters(s1)
    return FrameCount(published=len(published), posed=len(posed), seconds=s1["stamp"] - s0["stamp"],
                      **{k: c1[k] - c0[k] for k in c0})


class CpuMeter:
    """CPU time (user + system, all threads) the child processes spend between :meth:`start` and :meth:`stop`:
    what the code costs, whatever else the shared machine runs meanwhile."""

    def __init__(self, children) -> None:
        self.procs = {c.name: psutil.Process(c.proc.pid) for c in children}
        self.used: dict[str, float] = {}

    def _now(self) -> dict[str, float]:
        return {name: sum(p.cpu_times()[:2]) for name, p in self.procs.items()}

    def start(self) -> None:
        self.used = self._now()

    def stop(self) -> None:
        self.used = {name: t - self.used[name] for name, t in self._now().items()}


if __name__ == "__main__":
    sys.exit(echo())
