"""The robots of the load benchmark, in a process of their own: every robot's ``tracked_pose`` and scans over
real Zenoh until told to stop (SIGTERM or SIGINT), then what was sent into a JSON file.

Each robot declares its agent's liveliness token and publishes a pose near the spawn of ``stage1`` (inside
the start tolerance) at ``--hz`` and a 360-beam scan at 5 Hz, all robots on one tick. The file holds, per
robot, the pose stamps as they come out of the wire (CDR nanoseconds in seconds), the ticks that started more
than a period late, and the process's CPU seconds and wall seconds. It prints ``ready`` once its tokens and
publishers are declared.

    .venv/bin/python bench/pose_publisher.py --robots 10 --hz 30 --out sent.json
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
import threading
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from wire import codecs, keys  # noqa: E402
from wire.session import open_session  # noqa: E402

SCAN_EVERY = 6  # ticks between scans: 5 Hz at 30 Hz


def publish(names: list[str], hz: float, stop: threading.Event) -> tuple[dict[str, list[float]], int]:
    """Publish until ``stop``; (stamps sent per robot, ticks late by more than a period)."""
    session = open_session()
    try:
        tokens = [session.liveliness().declare_token(keys.agent_alive(ns)) for ns in names]
        pubs = {ns: (session.declare_publisher(keys.tracked_pose(ns)), session.declare_publisher(keys.scan(ns)))
                for ns in names}
        print("ready", flush=True)
        sent: dict[str, list[float]] = {ns: [] for ns in names}
        scan = np.full(360, 1.0, dtype=np.float32)
        period, late = 1.0 / hz, 0
        start, tick = time.monotonic(), 0
        while not stop.is_set():
            t = time.time()
            for i, ns in enumerate(names):
                pose_pub, scan_pub = pubs[ns]
                pose_pub.put(codecs.encode_pose_stamped(0.05 * np.cos(t + i), 0.05 * np.sin(t + i), 0.0, t))
                sent[ns].append(codecs.seconds(codecs.stamp(t)))
                if tick % SCAN_EVERY == 0:
                    scan_pub.put(codecs.encode_scan(scan, t))
            tick += 1
            delay = start + tick * period - time.monotonic()
            if delay < -period:
                late += 1
            stop.wait(max(0.0, delay))
        for token in tokens:
            token.undeclare()
        return sent, late
    finally:
        session.close()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--robots", type=int, default=10)
    ap.add_argument("--hz", type=float, default=30.0)
    ap.add_argument("--out", type=Path, required=True, help="JSON file written on stop")
    args = ap.parse_args()
    stop = threading.Event()
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: stop.set())
    wall, cpu = time.monotonic(), time.process_time()
    sent, late = publish([f"tb3_{i + 1}" for i in range(args.robots)], args.hz, stop)
    args.out.write_text(json.dumps({"sent": sent, "late_ticks": late, "cpu_s": time.process_time() - cpu,
                                    "wall_s": time.monotonic() - wall}))


if __name__ == "__main__":
    main()
