"""`arena foxglove`'s cost: the node's CPU seconds per simulated minute with one robot, without a client and with
one Foxglove client subscribed to every channel.

The virtual robot (`arena sim robot`, realistic models, stage2, with its 1280 x 720 camera at 30 frames per
simulated second) runs as its own process; this process plays the other parts over real Zenoh: the tracker (the
robot's truth republished as ``tracked_pose``, every physics tick, 30 Hz), the agent (``cmd_vel`` turning in a
0.33 m circle at 10 Hz, its status at 5 Hz), the tracker's status (10 Hz) and the service (a goal, and a
``trial_started`` event at the start of each window, so a trajectory holds one window's driving, as a trial
ends within its 100 s timeout). `arena foxglove --namespace tb3_1 --world stage2` serves it. Windows of ``--duration``
s alternate, ``--runs`` times: no client, then one client (headless Chromium through bench/foxglove_client.py,
subscribed to every channel, the camera thinned to the node's default 10 fps). Figures: the node's CPU time
(user + system, all threads, psutil) per simulated minute, median and range over the runs; what the client
received per simulated minute.

    .venv/bin/python bench/foxglove.py [--duration 60] [--runs 3] [--speed 1] [--write]

``--write`` records the section in BENCHMARKS.md; without it the section is only printed.
"""

from __future__ import annotations

import argparse
import json
import os
import random
import statistics
import sys
import threading
import time
from pathlib import Path

import psutil

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from arena.processes import ProcessGroup, arena_argv  # noqa: E402
from bench.foxglove_client import loopback_origin, watch  # noqa: E402
from bench.report import table, write_section  # noqa: E402
from wire import codecs, keys  # noqa: E402
from wire.session import open_session  # noqa: E402

NS = "tb3_1"
WORLD = "stage2"
CHROMIUM = "/usr/bin/chromium"


class Parts:
    """The tracker, the agent and the service as the node hears them."""

    def __init__(self) -> None:
        self.session = open_session()
        self.pose = self.session.declare_publisher(keys.tracked_pose(NS))
        self.truth = self.session.declare_subscriber(keys.sim_truth(NS), self._on_truth)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _on_truth(self, sample) -> None:
        o = codecs.decode_odom(sample.payload.to_bytes())
        self.pose.put(codecs.encode_pose_stamped(o.x, o.y, o.yaw, o.t))

    def start(self) -> None:
        self.session.put(keys.goal_pose(NS), codecs.encode_pose_stamped(1.2, 1.2, 0.0, time.time()))
        self.trial(1)
        self._thread.start()

    def trial(self, trial_id: int) -> None:
        """A trial starts (its trajectory with it): one per window, as trials end within 100 s."""
        self.session.put(keys.trial_events(), json.dumps({"type": "trial_started", "ns": NS, "trial_id": trial_id,
                                                          "goal": [1.2, 1.2], "state": "running"}))

    def _run(self) -> None:
        tick = 0
        while not self._stop.wait(0.1):
            self.session.put(keys.cmd_vel(NS), codecs.encode_twist(0.1, 0.3))
            self.session.put(keys.tracker_status(NS), json.dumps({"state": "tracking", "valid": True, "fps": 30.0}))
            if tick % 2 == 0:
                self.session.put(keys.agent_status(NS), json.dumps({"namespace": NS, "state": "driving",
                                                                     "cmd": {"linear": 0.1, "angular": 0.3}}))
            tick += 1

    def close(self) -> None:
        self._stop.set()
        self.truth.undeclare()
        self.session.close()


def cpu_seconds(proc: psutil.Process) -> float:
    t = proc.cpu_times()
    return t.user + t.system


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--duration", type=float, default=60.0, help="seconds of each window (default 60)")
    ap.add_argument("--runs", type=int, default=3, help="windows of each kind (default 3)")
    ap.add_argument("--speed", type=float, default=1.0, help="simulation speed (default 1: a window is a simulated minute)")
    ap.add_argument("--write", action="store_true", help="record the section in BENCHMARKS.md")
    args = ap.parse_args()
    os.environ["ARENA_ZENOH_PORT"] = str(random.randrange(20000, 40000, 20))  # a mesh of our own
    from playwright.sync_api import sync_playwright

    sim_minutes = args.duration * args.speed / 60.0
    cpu: dict[str, list[float]] = {"no client": [], "one client": []}
    received: list[dict[str, int]] = []
    with ProcessGroup() as group:
        robot = group.start("robot", arena_argv("sim", "robot", "--world", WORLD, "--namespace", NS, "--camera",
                                                "--speed", str(args.speed)))
        group.wait_for_line(robot, "ready", 120)
        node = group.start("foxglove", arena_argv("foxglove", "--port", "0", "--namespace", NS, "--world", WORLD))
        port = int(group.wait_for_line(node, "ready", 120).split("ws://127.0.0.1:")[1].split()[0])
        parts = Parts()
        parts.start()
        proc = psutil.Process(node.proc.pid)
        time.sleep(5.0)  # warm-up: first messages, channels made
        with sync_playwright() as p, loopback_origin() as origin:
            browser = p.chromium.launch(executable_path=CHROMIUM, args=["--headless=new", "--no-sandbox", "--disable-gpu"])
            page = browser.new_page()
            for run in range(args.runs):
                parts.trial(2 * run + 1)
                before = cpu_seconds(proc)
                time.sleep(args.duration)
                cpu["no client"].append((cpu_seconds(proc) - before) / sim_minutes)
                parts.trial(2 * run + 2)
                before = cpu_seconds(proc)
                seen = watch(page, origin, port, [], min_s=args.duration, max_s=args.duration + 30, keep=0)
                cpu["one client"].append((cpu_seconds(proc) - before) / sim_minutes)
                received.append({t: seen["counts"][t] for t in seen["counts"]} | {"_bytes": sum(seen["bytes"].values())})
                print(f"run {run + 1}: no client {cpu['no client'][-1]:.2f} s, one client {cpu['one client'][-1]:.2f} s "
                      f"CPU per simulated minute; client got {received[-1]['_bytes'] / 1e6:.1f} MB", flush=True)
            browser.close()
        parts.close()
        if not node.alive:
            raise SystemExit("the node died:\n" + "\n".join(node.lines[-20:]))

    rows = [[kind, f"{statistics.median(v):.2f}", f"{min(v):.2f}-{max(v):.2f}", f"{100 * statistics.median(v) / 60:.1f} %"]
            for kind, v in cpu.items()]
    topics = sorted({t for r in received for t in r if t != "_bytes"})
    per_minute = [[t, f"{statistics.median(r.get(t, 0) for r in received) / sim_minutes:.0f}"] for t in topics]
    mb = statistics.median(r["_bytes"] for r in received) / 1e6 / sim_minutes
    body = "\n\n".join([
        "## Foxglove live (`arena foxglove`)",
        f"`arena foxglove --namespace {NS} --world {WORLD}` serving one virtual robot (realistic models, 1280 x 720 "
        "camera at 30 frames per simulated second, scan at 5 Hz, odometry and a tracked pose at 30 Hz, statuses, a "
        f"trial starting with each window), speed {args.speed:g}; {args.runs} windows of {args.duration:g} s of each "
        "kind, alternating. The node's CPU time (user + system, all threads) per simulated minute; \"of one core\" is "
        "the median over the window.",
        table(["client", "CPU s per simulated minute (median)", "range", "of one core"], rows),
        f"What the one client received per simulated minute (median; {mb:.1f} MB in all, the camera thinned to 10 fps):",
        table(["topic", "messages"], per_minute),
        f"`.venv/bin/python bench/foxglove.py --duration {args.duration:g} --runs {args.runs} --speed {args.speed:g}`",
    ])
    print("\n" + body)
    if args.write:
        write_section("foxglove", body)


if __name__ == "__main__":
    main()
