"""End-to-end latency on loopback: camera frame -> tracker -> tracked_pose -> agent -> cmd_vel, in two modes.

``--mode hop`` (section ``pipeline``) measures each hop's own latency, the agent answering every pose at once.
``--mode deployed`` (section ``pipeline-deployed``, :mod:`bench.pipeline_deployed`) runs the control loop as
deployed, the camera at 30 Hz and the scans at 5 Hz from the virtual robot's own timing, and measures what the
robot feels: the age of the pose and of the scan when each cmd_vel leaves. ``--mode both`` (the default) runs
one after the other.

Hop mode: the real processes run as children (``arena tracker run --source zenoh``, ``arena agent run --pose tracker``,
OMP/MKL threads 1) on an embedded Zenoh mesh of their own port range. This script plays camera and robot over
real Zenoh: it renders stage2 frames of a Burger circling the centre (``sim.render.OverheadRenderer``, default
camera, written to a temp YAML for the tracker), JPEG-encodes them (quality 90, as the virtual camera) and
publishes them as CompressedImage stamped with their capture time, 30 per second; it publishes a goal, and for
each tracked pose the matching 360-beam scan (``sim.lidar.scan``) right away, so the agent acts on the fresh
pose. Timestamps are taken in this process on receipt (``perf_counter``):

  hop 1, tracker     frame published -> its tracked_pose received (JPEG decode, detection, filter, 2 transfers)
  hop 2, agent       scan published on that pose's arrival -> cmd_vel received (decode, network, 2 transfers)
  end to end         frame published -> cmd_vel received
  floor              empty-payload ping -> pong through a second process (``bench/pipeline_probe.py``),
                     same run, same mesh

Hops are reported as measured (nothing subtracted), next to the floor; the CPU time the tracker and the agent
spend per frame (psutil) is added as the figure that does not depend on what else the machine runs. Frames that
give no pose are counted by cause from the tracker's own counters (:func:`bench.pipeline_probe.count_frames`).

    .venv/bin/python bench/pipeline.py [--mode both] [--frames 300] [--warmup 30] [--fps 30] [--seconds 60]
                                       [--settle 5] [--camera robot,own]
"""

from __future__ import annotations

import argparse
import importlib.util
import math
import os
import random
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from arena.processes import ProcessGroup, arena_argv  # noqa: E402
from bench import pipeline_deployed  # noqa: E402
from bench.pipeline_probe import NS, CpuMeter, FrameCount, Probe, count_frames, p95_ms, stats  # noqa: E402
from bench.report import table, write_section  # noqa: E402
from sim.lidar import scan as lidar_scan  # noqa: E402
from sim.render import OverheadRenderer, RobotView  # noqa: E402
from wire.session import open_session  # noqa: E402

MARKER, WORLD = 0, "stage2"
RADIUS, SPEED = 1.2, 0.15            # m, m/s (clear of stage2's cylinders at +-0.6)
JPEG_QUALITY = 90
THREADS_1 = {"OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"}


def scene(n: int, fps: float, camera_yaml: Path) -> tuple[list[bytes], np.ndarray]:
    """JPEG frames and 360-beam scans of a Burger driving counter-clockwise on a circle round the goal."""
    r = OverheadRenderer(WORLD)
    r.camera.save(camera_yaml)
    w = SPEED / RADIUS
    phase = w * np.arange(n) / fps
    poses = np.column_stack([RADIUS * np.cos(phase), RADIUS * np.sin(phase), phase + math.pi / 2])
    jpegs = []
    for i, pose in enumerate(poses):
        frame, _ = r.render([RobotView(pose=tuple(pose), marker_id=MARKER, velocity=(SPEED, w))], t=i / fps)
        ok, data = cv2.imencode(".jpg", frame, [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY])
        assert ok, "JPEG encoding failed"
        jpegs.append(data.tobytes())
    return jpegs, lidar_scan(r.world, poses, np.random.default_rng(0))


def agent_model(tmp: Path, env: dict[str, str]) -> tuple[str, str]:
    """The shipped ddqn_stage2 if there is one, else a throwaway DDQN trained for 20 episodes (timing only)."""
    shipped = Path(importlib.util.find_spec("agent").origin).with_name("models") / "ddqn_stage2.pt"
    if shipped.is_file():
        return "ddqn_stage2", "the shipped `ddqn_stage2`"
    run = tmp / "ddqn_throwaway"
    subprocess.run(arena_argv("train", "--algo", "ddqn", "--world", WORLD, "--episodes", "20", "--out", str(run),
                              "--no-progress"), check=True, capture_output=True, env={**os.environ, **env})
    return str(run), ("a throwaway DDQN trained for 20 episodes (`arena train --algo ddqn --world stage2 "
                      "--episodes 20`; no shipped `ddqn_stage2` yet), for timing only")


def measure_floor(probe: Probe, n: int, fps: float) -> list[float]:
    """``n`` empty round trips at ``fps``, once the mesh has formed (a first pong came back)."""
    deadline = time.monotonic() + 30
    while probe.ping(1.0) is None:
        if time.monotonic() > deadline:
            raise RuntimeError("no pong from the echo process within 30 s")
    rtts = []
    for _ in range(n):
        time.sleep(1 / fps)
        rtt = probe.ping(0.5)
        if rtt is not None:
            rtts.append(rtt)
    return rtts


def stream(probe: Probe, jpegs: list[bytes], fps: float, warmup: int, frames: int, cpu: CpuMeter) -> range:
    """Publish the frames at ``fps`` without a break (the goal again every second); returns the measured frame
    indices: ``frames`` of them, ``warmup`` frames after the agent first drives."""
    start, measured = time.perf_counter(), None
    for i, jpeg in enumerate(jpegs):
        time.sleep(max(0.0, start + i / fps - time.perf_counter()))
        if i % round(fps) == 0:
            probe.send_goal()
        if measured is not None and i == measured.start:
            cpu.start()
        probe.send_frame(i, jpeg)
        if measured is None and probe.status.get("agent", {}).get("state") == "driving":
            measured = range(i + 1 + warmup, i + 1 + warmup + frames)
        if measured is not None and i + 1 == measured.stop:
            time.sleep(0.5)  # the last commands come in
            cpu.stop()
            return measured
    raise RuntimeError(f"the agent never drove within {len(jpegs) - warmup - frames} frames: "
                       f"agent {probe.status.get('agent')}, tracker {probe.status.get('tracker')}")


@dataclass
class Run:
    """What one run measured, seconds."""

    hop1: list[float]
    hop2: list[float]
    end_to_end: list[float]
    floor: list[float]
    decode: dict[int, list[float]]  # CPU seconds of decoding one frame, by cv2.imdecode flag
    driving: int              # measured commands that drove (linear > 0), not held
    jpeg_kib: float
    tracker_p95_ms: float | None  # the tracker's own figure (its status), last <= 600 frames, warm-up included
    cpu: dict[str, float]     # CPU seconds of the tracker and the agent over the measured frames
    load: float
    model_note: str
    frames: FrameCount        # what became of the measured frames


def measure(frames: int, warmup: int, fps: float) -> Run:
    os.environ["ARENA_ZENOH_PORT"] = str(random.randrange(40000, 50000, 20))  # a mesh of this run's own
    cv2.setNumThreads(1)
    load = os.getloadavg()[0]
    with tempfile.TemporaryDirectory(prefix="bench-pipeline-") as tmp, ProcessGroup(env=THREADS_1) as group:
        tmp = Path(tmp)
        model, model_note = agent_model(tmp, THREADS_1)
        setup = 300  # frames for the tracker to calibrate on the first one and the agent to start driving
        jpegs, scans = scene(setup + warmup + frames, fps, tmp / "camera.yaml")
        decode = {cv2.IMREAD_COLOR: [], cv2.IMREAD_GRAYSCALE: []}
        for data in jpegs[:100]:
            for flag, times in decode.items():
                t = time.thread_time()
                cv2.imdecode(np.frombuffer(data, np.uint8), flag)
                times.append(time.thread_time() - t)
        session = open_session()
        probe = Probe(session, scans)
        echo = [sys.executable, str(Path(__file__).with_name("pipeline_probe.py"))]
        tracker = arena_argv("tracker", "run", "--source", "zenoh", "--world", WORLD,
                             "--camera", str(tmp / "camera.yaml"), "--robot", f"{MARKER}={NS}")
        agent = arena_argv("agent", "run", "--model", model, "--namespace", NS, "--pose", "tracker")
        children = [group.start("echo", echo), group.start("tracker", tracker), group.start("agent", agent)]
        for child in children:
            group.wait_for_line(child, "ready", 120)
        floor = measure_floor(probe, frames, fps)
        cpu = CpuMeter(children[1:])
        measured = stream(probe, jpegs, fps, warmup, frames, cpu)
        probe.close()
        session.close()
    cmds = [i for i in measured if i in probe.commanded]
    frames = count_frames(probe.tracker_statuses, list(probe.stamps.values()), probe.pose_stamps,
                          probe.stamps[measured.start], probe.stamps[measured.stop - 1])
    return Run(hop1=[probe.posed[i] - probe.sent[i] for i in measured if i in probe.posed],
               hop2=[probe.commanded[i][0] - probe.scanned[i] for i in cmds],
               end_to_end=[probe.commanded[i][0] - probe.sent[i] for i in cmds],
               floor=floor, decode=decode, driving=sum(probe.commanded[i][1] > 0 for i in cmds),
               jpeg_kib=float(np.median([len(j) for j in jpegs])) / 1024,
               tracker_p95_ms=probe.status.get("tracker", {}).get("latency_p95_ms"), cpu=cpu.used, load=load,
               model_note=model_note, frames=frames)


def report(run: Run, frames: int, warmup: int, fps: float) -> str:
    rows = [["hop 1: frame published -> tracked_pose received (tracker)", *stats(run.hop1)],
            ["hop 2: scan published -> cmd_vel received (agent)", *stats(run.hop2)],
            ["end to end: frame published -> cmd_vel received", *stats(run.end_to_end)],
            ["floor: empty Zenoh message round trip (2 processes)", *stats(run.floor)],
            ["for reference: JPEG decode of one frame to gray, as the tracker does (CPU time, 1 thread, benchmark "
             "process)", *stats(run.decode[cv2.IMREAD_GRAYSCALE])],
            ["for reference: the same to BGR, as the tracker did before (same)", *stats(run.decode[cv2.IMREAD_COLOR])]]
    p95 = p95_ms(run.end_to_end)
    per_frame = {name: 1e3 * seconds / frames for name, seconds in run.cpu.items()}
    return "\n\n".join([
        "## End-to-end latency on loopback, hop by hop (`bench/pipeline.py --mode hop`)",
        "What each hop costs when nothing waits: the benchmark plays camera and robot and answers every tracked "
        "pose at once with its scan, so the agent decides on each pose as soon as it arrives. This is the "
        "pipeline's own latency, not what a robot feels: the deployed agent decides when a scan arrives (5 Hz) on "
        "the pose it holds then (the next section).",
        f"The real `arena tracker run --source zenoh` and `arena agent run --pose tracker` (OMP/MKL threads 1) on an "
        f"embedded Zenoh mesh; the benchmark publishes {WORLD} frames of a Burger circling at {SPEED} m/s "
        f"(1280 x 720, default camera, JPEG quality {JPEG_QUALITY}, median {run.jpeg_kib:.0f} KiB) at {fps:g} Hz, "
        "stamped with their capture time, the goal, and on each tracked pose the matching 360-beam scan. Times are "
        "taken on receipt in the benchmark process, nothing subtracted: each hop includes two Zenoh transfers, and "
        "**the loopback timings include the JPEG decode in the tracker** (hop 1; it decodes straight to gray, all it "
        f"reads; a camera handing over raw frames would not need it). Median, p95 and p99 over {frames} frames "
        f"after {warmup} warm-up frames; the floor is "
        f"measured in the same run, {len(run.floor)} pings at the same rate. Agent model: {run.model_note}.",
        table(["", "median (ms)", "p95 (ms)", "p99 (ms)", "n"], rows),
        f"Frames published {frames}, tracked poses received {len(run.hop1)}, commands received "
        f"{len(run.end_to_end)} ({run.driving} driving). Frames without a pose, by cause (the tracker's counters "
        f"between its statuses about the frames just before and just after the measured ones): "
        f"{run.frames.describe()} The tracker's own processing time (frame taken -> poses "
        f"published, from its status, last frames incl. warm-up): p95 {run.tracker_p95_ms} ms. Load average at the "
        f"start: {run.load:.2f} on {os.cpu_count()} cores shared with other work.",
        f"CPU time per measured frame (user + system, all threads, independent of what else runs): tracker "
        f"{per_frame['tracker']:.2f} ms, agent {per_frame['agent']:.2f} ms, together {sum(per_frame.values()):.2f} ms.",
        f"Target: tracker + agent processing <= 10 ms p95 end to end. Measured end to end, with the transfers and "
        f"the JPEG decode: p95 {p95:.2f} ms, target {'met' if p95 <= 10 else 'NOT met'}.",
        f"Command: `.venv/bin/python bench/pipeline.py --mode hop --frames {frames} --warmup {warmup} --fps {fps:g}`",
    ])


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--mode", choices=["hop", "deployed", "both"], default="both",
                    help="hop: each hop answered at once; deployed: the control loop as deployed (default both)")
    ap.add_argument("--frames", type=int, default=300, help="hop: measured frames (default 300)")
    ap.add_argument("--warmup", type=int, default=30, help="hop: frames after the agent first drives (default 30)")
    ap.add_argument("--fps", type=float, default=30.0, help="hop: frame rate (default 30)")
    ap.add_argument("--seconds", type=float, default=60.0, help="deployed: measured seconds (default 60)")
    ap.add_argument("--settle", type=float, default=5.0,
                    help="deployed: seconds of driving before the measurement (default 5)")
    ap.add_argument("--camera", default="robot,own",
                    help="deployed: which cameras, comma-separated: robot (in the robot's process, as arena demo runs "
                         "one robot), own (arena sim camera, its own process) (default robot,own)")
    args = ap.parse_args()
    if args.frames < 1 or args.warmup < 0 or not args.fps > 0 or not args.seconds > 0 or args.settle < 0:
        ap.error("--frames >= 1, --warmup >= 0, --fps > 0, --seconds > 0 and --settle >= 0 please")
    cameras = [c for c in args.camera.split(",") if c]
    if not cameras or any(c not in pipeline_deployed.CAMERAS for c in cameras):
        ap.error(f"--camera: one or more of {', '.join(pipeline_deployed.CAMERAS)}, comma-separated")
    if args.mode in ("hop", "both"):
        body = report(measure(args.frames, args.warmup, args.fps), args.frames, args.warmup, args.fps)
        print(body)
        write_section("pipeline", body)
    if args.mode in ("deployed", "both"):
        runs = {camera: pipeline_deployed.measure(args.seconds, args.settle, camera) for camera in cameras}
        body = pipeline_deployed.report(runs, args.seconds, args.settle)
        print(body)
        write_section("pipeline-deployed", body)
    return 0


if __name__ == "__main__":
    sys.exit(main())
