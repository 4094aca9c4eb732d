"""Tracker speed and accuracy on rendered frames of the reference set-up (sim/camera_scenes.py).

Single thread (``cv2.setNumThreads(1)``). At 1280 x 720 and 1920 x 1080, every frame of a TurtleBot3
Burger driven at its limits is handed in turn to OpenCV's default ``ArucoDetector`` on the full frame (the
baseline, grey conversion included) and to three pipelines: tracking (default settings), the same with a
second whitelisted robot that never shows up (a full-frame search every 30 frames looks for it), and
full-frame mode (the whole frame searched every frame). Time per frame is the median over repeats of each
repeat's median / p95.

The live part feeds pre-rendered frames at 60 frames/s through a newest-frame slot (what the camera grab
thread does) into the live node, which publishes over a real Zenoh session: processing latency (frame
taken -> poses published), latency from the frame's arrival, frames dropped. The node has seen the clip's first
frame (its full-frame search) before the clock starts.

    .venv/bin/python bench/tracker.py [--frames 300] [--repeats 3] [--live-seconds 10]
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import sys
import threading
import time
from pathlib import Path

import cv2
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from bench.report import table, write_section  # noqa: E402
from sim import camera_scenes  # noqa: E402
from sim.render import RobotView  # noqa: E402
from tracker.accuracy import compare  # noqa: E402
from tracker.config import RoiSettings, TrackerConfig  # noqa: E402
from tracker.filter import wrap  # noqa: E402
from tracker.node import TrackerNode  # noqa: E402
from tracker.pipeline import TrackerPipeline  # noqa: E402
from tracker.pose_files import TruthRow  # noqa: E402
from tracker.source_live import LatestSlot  # noqa: E402
from wire.session import open_session  # noqa: E402

RESOLUTIONS = [(1280, 720), (1920, 1080)]
MODES = ["tracking", "tracking, 1 robot absent", "full frame"]
DT = 1 / 60


def _pipelines(r) -> dict[str, TrackerPipeline]:
    """Default settings; with a second whitelisted robot that never shows (a full-frame search every 30
    frames looks for it); and full-frame mode."""
    base = TrackerConfig(**camera_scenes.tracker_fields(r))
    return {"tracking": TrackerPipeline(base),
            "tracking, 1 robot absent": TrackerPipeline(dataclasses.replace(base, whitelist={0: "tb3_1", 1: "tb3_2"})),
            "full frame": TrackerPipeline(dataclasses.replace(base, roi=RoiSettings(tracking=False)))}


def _stats(ms) -> tuple[float, float]:
    return float(np.median(ms)), float(np.percentile(ms, 95))


class _Clock:
    """Wall and thread-CPU time of a block: on a shared machine the CPU time is what the code itself costs,
    the wall time adds whatever else ran meanwhile."""

    def __init__(self) -> None:
        self.wall: list[float] = []
        self.cpu: list[float] = []

    def __enter__(self):
        self._start = (time.perf_counter(), time.thread_time())

    def __exit__(self, *exc) -> None:
        self.wall.append(time.perf_counter() - self._start[0])
        self.cpu.append(time.thread_time() - self._start[1])


def corner_yaw(floor, detector, gray: np.ndarray, marker_height: float) -> float | None:
    """Yaw from the four subpixel corners alone (the approach the edge fit replaces), on the marker plane."""
    corners, ids, _ = detector.detectMarkers(gray)
    if ids is None:
        return None
    p = floor.image_to_plane(corners[0].reshape(4, 2), marker_height)
    along = (p[1] - p[0]) + (p[2] - p[3])  # the two edges along the marker's x axis
    across = (p[0] - p[3]) + (p[1] - p[2])  # the two along its y axis, turned onto x below
    v = along + np.array([across[1], -across[0]])
    return math.atan2(v[1], v[0])


def speed_and_accuracy(width: int, height: int, frames: int, repeats: int) -> dict:
    r = camera_scenes.renderer(width, height)
    dictionary = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50)
    baseline = cv2.aruco.ArucoDetector(dictionary, cv2.aruco.DetectorParameters())
    subpix_params = cv2.aruco.DetectorParameters()
    subpix_params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
    subpix = cv2.aruco.ArucoDetector(dictionary, subpix_params)
    corner_errors = []
    names = ["default ArUco", *MODES]
    per_repeat: dict[str, list[tuple[float, ...]]] = {name: [] for name in names}
    poses, truth = [], []
    for rep in range(repeats):
        traj = camera_scenes.burger_trajectory(frames, DT, (0.5, -3.5, 0.8), seed=10 + rep)
        pipes = _pipelines(r)
        clocks = {name: _Clock() for name in names}
        for f in camera_scenes.render_frames(r, {0: traj}):
            with clocks["default ArUco"]:
                baseline.detectMarkers(cv2.cvtColor(f.image, cv2.COLOR_BGR2GRAY))
            if rep == 0:
                gray = cv2.cvtColor(f.image, cv2.COLOR_BGR2GRAY)
                yaw = corner_yaw(pipes["tracking"].floor, subpix, gray, r.options.marker_height)
                corner_errors.append(math.inf if yaw is None else abs(wrap(yaw - f.truth[0][3])))
            order = list(pipes.items())
            for name, pipe in order[f.index % len(order):] + order[:f.index % len(order)]:  # no pipeline always first
                with clocks[name]:
                    out = pipe.process(f.image, f.t)
                if name == "tracking":
                    key = rep * frames + f.index
                    poses += [(key, p) for p in out]
                    truth += [TruthRow(key, f.t, "tb3_1", x, y, yaw, vis) for _, x, y, yaw, vis in f.truth]
        for name, clock in clocks.items():
            per_repeat[name].append(_stats(np.array(clock.wall) * 1e3) + _stats(np.array(clock.cpu) * 1e3))
    timing = {name: tuple(float(np.median(column)) for column in zip(*stats)) for name, stats in per_repeat.items()}
    return {"timing": timing, "accuracy": compare(poses, truth),
            "corner_yaw_p95": float(np.degrees(np.percentile(corner_errors, 95)))}


def parallax(width: int, height: int) -> tuple[float, float]:
    """Worst position error (mm) over a grid of static robots, with and without the parallax correction."""
    r = camera_scenes.renderer(width, height)
    spots = [(x, y) for x in np.linspace(0.25, 3.75, 6) for y in np.linspace(-3.75, -0.25, 6)]
    worst = []
    for height_m in (r.options.marker_height, 0.0):
        config = TrackerConfig(**camera_scenes.tracker_fields(r, marker_height=height_m))
        errors = []
        for i, (x, y) in enumerate(spots):
            image = r.render([RobotView((x, y, 0.3 * i), 0)], 0.0)[0]
            pose = TrackerPipeline(config).process(image, 0.0)[0]
            errors.append(math.hypot(pose.x - x, pose.y - y) if pose.valid else math.inf)
        worst.append(1e3 * max(errors))
    return worst[0], worst[1]


def live(width: int, height: int, seconds: float) -> dict:
    """The live node at 60 frames/s on a looping clip of a robot circling at 0.22 m/s, 2.83 rad/s."""
    r = camera_scenes.renderer(width, height)
    n = 133  # one full circle at 60 frames/s
    w = 2 * math.pi / (n * DT)
    v = camera_scenes.BURGER_V
    clip = []
    for i in range(n):
        yaw = w * i * DT
        pose = (2.0 + v / w * math.sin(yaw), -2.0 - v / w * math.cos(yaw), yaw)
        clip.append(r.render([RobotView(pose, 0, (v, w))], i * DT)[0])
    session, listener = open_session(), open_session()
    received = [0]
    listener.declare_subscriber("tb3_1/tracked_pose", lambda sample: received.__setitem__(0, received[0] + 1))
    slot = LatestSlot()
    total = int(seconds * 60)

    def camera() -> None:
        start = time.perf_counter()
        for k in range(1, total + 1):
            time.sleep(max(0.0, start + k * DT - time.perf_counter()))
            slot.put((clip[k % n], k * DT, time.perf_counter()))
        slot.close()

    node = TrackerNode(session, ["tb3_1"], TrackerPipeline(TrackerConfig(**camera_scenes.tracker_fields(r))))
    node.handle(clip[0], 0.0)  # the first frame (full-frame search, first calls) before the clock starts
    node.latencies.clear()
    feeder = threading.Thread(target=camera, daemon=True)
    arrival_latency, states, clock = [], [], _Clock()
    try:
        feeder.start()
        while (item := slot.take(timeout=1.0)) is not None:
            image, t, arrived = item
            with clock:
                states.append(node.handle(image, t)[0].state)
            arrival_latency.append(time.perf_counter() - arrived)
        feeder.join()
        time.sleep(0.2)
    finally:
        session.close()
        listener.close()
    processing = np.array(node.latencies) * 1e3
    return {"offered": total, "processed": len(states), "dropped": slot.dropped,
            "tracking": states.count("tracking") / max(len(states), 1), "received": received[0],
            "processing": _stats(processing), "arrival": _stats(np.array(arrival_latency) * 1e3),
            "cpu": _stats(np.array(clock.cpu) * 1e3)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--frames", type=int, default=300, help="frames per repeat (default 300)")
    parser.add_argument("--repeats", type=int, default=3, help="repeats of each sequence (default 3)")
    parser.add_argument("--live-seconds", type=float, default=10.0, help="length of each live run (default 10 s)")
    args = parser.parse_args()
    cv2.setNumThreads(1)
    speed_rows, acc_rows, live_rows = [], [], []
    for width, height in RESOLUTIONS:
        res = f"{width} x {height}"
        got = speed_and_accuracy(width, height, args.frames, args.repeats)
        t = got["timing"]
        base = t["default ArUco"]
        for name in ["default ArUco", *MODES]:
            wall_med, wall_p95, cpu_med, cpu_p95 = t[name]
            speed_rows.append([res, name, f"{wall_med:.2f}", f"{wall_p95:.2f}", f"{cpu_med:.2f}", f"{cpu_p95:.2f}",
                               f"{base[0] / wall_med:.1f}x", f"{base[3] / cpu_p95:.1f}x"])
        a = got["accuracy"]
        corrected, uncorrected = parallax(width, height)
        acc_rows.append([res, a.visible, f"{a.position_mean_mm:.2f}", f"{a.position_p95_mm:.2f}",
                         f"{a.position_max_mm:.2f}",
                         f"{a.yaw_p95_deg:.2f}", f"{a.yaw_max_deg:.2f}", f"{got['corner_yaw_p95']:.2f}",
                         f"{100 * a.detection_rate:.2f}", a.wrong_id,
                         f"{corrected:.1f} / {uncorrected:.0f}"])
        lv = live(width, height, args.live_seconds)
        live_rows.append([res, lv["offered"], lv["processed"], lv["dropped"], lv["received"],
                          f"{100 * lv['tracking']:.1f}", f"{lv['processing'][0]:.2f}", f"{lv['processing'][1]:.2f}",
                          f"{lv['arrival'][0]:.2f}", f"{lv['arrival'][1]:.2f}", f"{lv['cpu'][1]:.2f}"])
        print(res, t, a.text(), f"parallax worst {corrected:.1f} / {uncorrected:.0f} mm", lv, sep="\n", flush=True)
    load = os.getloadavg()[0]
    body = "\n\n".join([
        "### Tracker (`python bench/tracker.py`)",
        f"Rendered stage3 frames (wide-angle k1 = -0.2, 0.12 m DICT_4X4_50 marker 0.20 m up, noise sigma 3, gain "
        f"0.65-1.35, motion blur {camera_scenes.EXPOSURE * 1e3:.0f} ms = 5 px at 1080p), a TurtleBot3 Burger at 0.22 m/s "
        f"switching turns up to 2.84 rad/s. Single thread; {args.repeats} repeats of {args.frames} frames; "
        f"median over repeats. Load average during the run: {load:.1f}.",
        "Time per frame (ms), BGR frame in -> poses out, wall clock and the thread's CPU time (the code's own cost; "
        "on a shared machine the wall p95 of this busy loop mostly counts other processes preempting it); "
        "speed-up against OpenCV's default ArucoDetector on the full frame in the same run:",
        table(["resolution", "method", "wall median", "wall p95", "CPU median", "CPU p95", "speed-up (wall median)",
               "speed-up (CPU p95)"], speed_rows),
        "Accuracy of the tracking pipeline over all repeats. \"4-corner yaw\": yaw from the four "
        "CORNER_REFINE_SUBPIX corners alone (first repeat), what the edge fit replaces. Parallax: worst error "
        "over a 6 x 6 grid of static robots covering the arena, corrected / without the correction:",
        table(["resolution", "frames", "pos mean mm", "pos p95 mm", "pos max mm", "yaw p95 deg", "yaw max deg",
               "4-corner yaw p95 deg", "detected %", "wrong id", "parallax worst mm"], acc_rows),
        f"Live node at 60 frames/s for {args.live_seconds:g} s (newest-frame slot, real Zenoh session, "
        "PoseStamped + JSON status published): processing = frame taken -> poses published; from arrival = "
        "frame put in the slot -> poses published:",
        table(["resolution", "offered", "processed", "dropped", "poses received", "tracking %", "processing median ms",
               "processing p95 ms", "from arrival median ms", "from arrival p95 ms", "CPU p95 ms"], live_rows),
    ])
    write_section("tracker", body)
    print(body)


if __name__ == "__main__":
    main()
