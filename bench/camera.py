"""What recording the camera costs the evaluation service: CPU time per robot and storage per trial minute.

`arena serve` runs as its own process (real uvicorn, SQLite in a temp dir, real-arena mode). This process plays
one robot over real Zenoh: ``tracked_pose`` at 30 Hz, a 360-beam scan at 5 Hz, an agent liveliness token, and
the overhead camera at 30 fps (stage1 rendered by the simulator's camera, 1280 x 720 JPEG quality 90 as `arena
sim robot --camera` sends them, plus a real sensor's noise of 2 grey levels, which JPEG pays for in size and the
MCAP's compression cannot squeeze out; rendered once before the runs, so rendering costs nothing during them).
Each run is one trial of ``--seconds`` (started through the API, aborted at the end) on a fresh service, in one of
three set-ups, interleaved run by run: no camera on the network (what the service cost before it had a camera
at all), the camera with ``--record-camera off`` (the live view's subscription only) and the default
``--record-camera 10``. Figures: the service's CPU time (user + system, psutil) during the trial per minute of
trial, median and range over the runs; the camera's stored size per trial minute and the MCAP export's size.

    .venv/bin/python bench/camera.py [--seconds 60] [--runs 3]
"""

from __future__ import annotations

import argparse
import os
import random
import statistics
import sys
import tempfile
import threading
import time
from pathlib import Path

import cv2
import httpx
import numpy as np
import psutil

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from bench.eval_load import start_service, start_trials  # noqa: E402
from bench.report import table, write_section  # noqa: E402
from wire import codecs, keys  # noqa: E402
from wire.session import open_session  # noqa: E402

NS = "tb3_1"
POSE_HZ, CAMERA_FPS = 30.0, 30.0
# set-up -> (the service's --record-camera, or None for its default; whether the robot publishes the camera)
SETUPS = {"no camera": (None, False), "camera, --record-camera off": ("off", True),
          "camera, --record-camera 10 (default)": ("10", True)}
NOISE = 2.0  # grey levels of sensor noise in the rendered frames


def stated_mb(jpeg_bytes: float) -> float:
    """The bound the README states for a 60 s trial's MCAP at the default 10 fps: 600 frames of this size, 5 %
    for the CDR, MCAP records and index, and 1 MB for poses, scans and commands."""
    return (600 * jpeg_bytes * 1.05 + 1e6) / 1e6


def render_frames(n: int = 30) -> list[bytes]:
    """JPEGs of stage1 seen by the simulator's default camera, the robot at different places."""
    from sim.render import OverheadRenderer, RenderOptions, RobotView

    renderer = OverheadRenderer("stage1", options=RenderOptions(noise_sigma=NOISE))
    frames = []
    for k in range(n):
        a = 2 * np.pi * k / n
        image, _ = renderer.render(robots=[RobotView(pose=(0.05 * np.cos(a), 0.05 * np.sin(a), a), marker_id=0)])
        frames.append(cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, 90])[1].tobytes())
    return frames


class Robot:
    """Poses near the spawn, scans, the agent's token and (with ``frames``) the camera, until closed."""

    def __init__(self, frames: list[bytes] | None) -> None:
        self.frames = frames
        self.session = open_session()
        self.token = self.session.liveliness().declare_token(keys.agent_alive(NS))
        self.pose_pub = self.session.declare_publisher(keys.tracked_pose(NS))
        self.scan_pub = self.session.declare_publisher(keys.scan(NS))
        self.camera_pub = self.session.declare_publisher(keys.camera_image())
        self.sent = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        scan = np.full(360, 1.0, dtype=np.float32)
        start, tick = time.monotonic(), 0
        while not self._stop.is_set():
            t = time.time()
            self.pose_pub.put(codecs.encode_pose_stamped(0.05 * np.cos(t), 0.05 * np.sin(t), 0.0, t))
            if tick % 6 == 0:
                self.scan_pub.put(codecs.encode_scan(scan, t))
            if self.frames:  # the camera runs at the pose rate here: 30 Hz
                self.camera_pub.put(codecs.encode_compressed_image(self.frames[tick % len(self.frames)], t))
                self.sent += 1
            tick += 1
            time.sleep(max(0.0, start + tick / POSE_HZ - time.monotonic()))

    def close(self) -> None:
        self._stop.set()
        self._thread.join()
        self.session.close()


def one_run(record: str | None, frames: list[bytes] | None, seconds: float) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        server, url = start_service(Path(tmp), 1000, [] if record is None else ["--record-camera", record], psutil.Popen)
        robot = Robot(frames)
        try:
            token = (Path(tmp) / "token").read_text().strip()
            api = httpx.Client(base_url=url, headers={"Authorization": f"Bearer {token}"}, timeout=60)
            trial = start_trials(api, [NS])[NS]
            before, wall = server.cpu_times(), time.monotonic()
            time.sleep(seconds)
            after, wall = server.cpu_times(), time.monotonic() - wall
            api.post(f"/api/trials/{trial}/abort", json={"operator": "bench", "reason": "end of benchmark"})
            camera = api.get(f"/api/trials/{trial}/camera").json()
            mcap = len(api.get(f"/api/trials/{trial}/export.mcap").content)
            reason = next(e["detail"]["reason"] for e in api.get(f"/api/trials/{trial}/events").json()
                          if e["kind"] == "trial_finished")
        finally:
            robot.close()
            server.terminate()
            server.wait(30)
    cpu = (after.user + after.system) - (before.user + before.system)
    return {"cpu_per_min": 60 * cpu / wall, "wall": wall, "frames": camera["frames"], "camera_mb": camera["bytes"] / 1e6,
            "mcap_mb": mcap / 1e6, "reason": reason, "sent": robot.sent}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=60.0, help="seconds of each trial (default 60)")
    ap.add_argument("--runs", type=int, default=3, help="runs of each set-up (default 3)")
    args = ap.parse_args()
    os.environ["ARENA_ZENOH_PORT"] = str(random.randrange(20000, 40000, 20))  # a mesh of our own
    frames = render_frames()
    results: dict[str, list[dict]] = {name: [] for name in SETUPS}
    for k in range(args.runs):
        for name, (record, camera) in SETUPS.items():
            r = one_run(record, frames if camera else None, args.seconds)
            results[name].append(r)
            print(f"run {k + 1} {name}: {r['cpu_per_min']:.2f} CPU s per trial minute, {r['frames']} frames "
                  f"({r['camera_mb']:.1f} MB), MCAP {r['mcap_mb']:.1f} MB, ended {r['reason']}", flush=True)
    report(args, frames, results)


def report(args, frames: list[bytes], results: dict[str, list[dict]]) -> None:
    rows, medians = [], {}
    for name, runs in results.items():
        cpu = [r["cpu_per_min"] for r in runs]
        medians[name] = statistics.median(cpu)
        per_min = [60 * r["camera_mb"] / r["wall"] for r in runs]
        mcap = [60 * r["mcap_mb"] / r["wall"] for r in runs]
        rows.append([name, len(runs), f"{medians[name]:.2f}", f"{min(cpu):.2f}-{max(cpu):.2f}",
                     f"{100 * medians[name] / 60:.1f}", f"{statistics.median(per_min):.1f}",
                     f"{statistics.median(mcap):.1f}", f"{statistics.median(r['frames'] for r in runs):.0f}"])
    off, on, none = (medians[n] for n in ("camera, --record-camera off", "camera, --record-camera 10 (default)",
                                          "no camera"))
    default = results["camera, --record-camera 10 (default)"]
    mcap_60 = max(60 * r["mcap_mb"] / r["wall"] for r in default)
    jpeg = statistics.mean(len(f) for f in frames)
    bound = stated_mb(jpeg)
    body = "\n".join([
        "## Camera recording (`evaluation/camera.py`)",
        "",
        f"`arena serve` (real-arena mode, SQLite) following one robot that publishes `tracked_pose` at 30 Hz, scans "
        f"at 5 Hz and the overhead camera at {CAMERA_FPS:g} fps (stage1 rendered by the simulator's camera, "
        f"1280 x 720, JPEG q90, sensor noise {NOISE:g} grey levels, {jpeg / 1e3:.0f} kB a frame); one trial of "
        f"{args.seconds:g} s per run on a fresh service, "
        f"{args.runs} runs per set-up, interleaved. CPU = the service process's user + system time during the trial. "
        "Targets: recording costs <= 10 % more CPU per robot than not recording; a 60 s trial's MCAP under the "
        "stated size.",
        "",
        table(["set-up", "runs", "service CPU s per trial minute (median)", "range", "% of a core",
               "camera stored (MB per trial minute)", "MCAP (MB per trial minute)", "frames stored"], rows),
        "",
        f"- recording at the default 10 fps vs `--record-camera off`: **{100 * (on / off - 1):+.1f} %** CPU "
        f"(target <= +10 %: **{'met' if on <= 1.1 * off else 'missed'}**); receiving the 30 fps camera at all "
        f"(off vs no camera): {100 * (off / none - 1):+.1f} %",
        f"- storage at the default rate: {statistics.median(60 * r['camera_mb'] / r['wall'] for r in default):.1f} MB "
        f"of frames per trial minute; the largest MCAP per minute: {mcap_60:.1f} MB (stated bound for a 60 s "
        f"trial of this camera, 600 frames + 5 % + 1 MB: {bound:.0f} MB: **{'met' if mcap_60 < bound else 'missed'}**); "
        "a 1920 x 1080 camera's JPEGs are about 2.25x larger; the per-trial cap (`--camera-cap-mb`, 200 MB) bounds "
        "any camera",
        f"- machine load average (1 min) at the end: {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores",
        "",
        f"Command: `.venv/bin/python bench/camera.py --seconds {args.seconds:g} --runs {args.runs}`",
    ])
    print(body)
    write_section("camera", body)


if __name__ == "__main__":
    main()
