"""The evaluation service flooded by made-up robots: 50,000 namespaces publishing status and odometry.

Any process on the Zenoh mesh can publish under any namespace. `arena serve` runs as its own process (no
simulator, SQLite in a temp dir, one configured robot ``--robot tb3_1``); a separate publisher process puts
``arena/NS/agent/status`` (JSON) and ``NS/odom`` (CDR) for ``--namespaces`` made-up namespaces, round after
round, for ``--seconds``. Measured: the service's RSS before, at its highest during, and after the flood;
``/api/health`` latency p50/p99 idle and under the flood, each without and with ``--sse`` browsers on
``/api/live/stream``; the size of ``/api/live/state`` and the bytes each browser's stream carried.
Targets: RSS within +10 % of idle (during and after), health p99 within 2x of idle.

    .venv/bin/python bench/flood.py [--namespaces 50000] [--seconds 15] [--sse 10] [--write]

``--write`` records the section in BENCHMARKS.md; without it the section is only printed.
"""

from __future__ import annotations

import argparse
import json
import os
import random
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import httpx
import numpy as np
import psutil

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from bench.report import table, write_section  # noqa: E402

COMMAND = "python bench/flood.py"
PHASE_S = 15.0  # default length of each measured phase


def publish(n: int, seconds: float) -> None:
    """The flooding process: status and odom for ``n`` namespaces, as fast as one process can put them."""
    from wire import codecs, keys
    from wire.session import open_session

    session = open_session()
    time.sleep(2.0)  # let the mesh connect to the service
    names = [f"fake_{i}" for i in range(n)]
    status = json.dumps({"state": "ready", "model": "forged"}).encode()
    puts, rounds, t_end = 0, 0, time.monotonic() + seconds
    while time.monotonic() < t_end:
        t = time.time()
        for ns in names:
            session.put(keys.agent_status(ns), status)
            session.put(keys.odom(ns), codecs.encode_odom(0.0, 0.0, 0.0, 0.0, 0.0, t))
            puts += 2
            if puts % 2000 == 0 and time.monotonic() >= t_end:
                break
        rounds += 1
    print(json.dumps({"puts": puts, "rounds": rounds, "seconds": seconds}), flush=True)
    session.close()


class Service:
    def __init__(self, data_dir: Path, env: dict[str, str]) -> None:
        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            port = s.getsockname()[1]
        self.proc = subprocess.Popen([sys.executable, "-m", "arena.cli", "serve", "--port", str(port), "--data-dir",
                                      str(data_dir), "--robot", "tb3_1"], stdout=subprocess.DEVNULL, env=env)
        self.url = f"http://127.0.0.1:{port}"
        self.ps = psutil.Process(self.proc.pid)
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and self.proc.poll() is None:
            try:
                if httpx.get(f"{self.url}/api/health", timeout=1).status_code == 200:
                    return
            except httpx.HTTPError:
                time.sleep(0.2)
        self.proc.kill()
        raise SystemExit(f"arena serve did not come up on {self.url}")

    def rss_mb(self) -> float:
        return self.ps.memory_info().rss / 2**20

    def cpu_s(self) -> float:
        t = self.ps.cpu_times()
        return t.user + t.system

    def close(self) -> None:
        self.proc.terminate()
        try:
            self.proc.wait(20)
        except subprocess.TimeoutExpired:
            self.proc.kill()


class Browsers:
    """``n`` clients reading ``/api/live/stream``; counts the bytes each got."""

    def __init__(self, url: str, n: int) -> None:
        self.url, self.total = url, [0] * n
        self._stop = threading.Event()
        self._threads = [threading.Thread(target=self._read, args=(i,), daemon=True) for i in range(n)]
        for th in self._threads:
            th.start()

    def _read(self, i: int) -> None:
        try:
            with httpx.stream("GET", f"{self.url}/api/live/stream", timeout=httpx.Timeout(30, read=30)) as r:
                for chunk in r.iter_raw():
                    self.total[i] += len(chunk)
                    if self._stop.is_set():
                        return
        except httpx.HTTPError:
            pass

    def close(self) -> None:
        self._stop.set()
        for th in self._threads:
            th.join(5)


def health_latency(service: Service, seconds: float, rss: list[float], hz: float = 20.0) -> dict[str, float]:
    """GET /api/health ``hz`` times a second for ``seconds`` (sampling the RSS meanwhile): p50/p99 in ms,
    and how many did not answer 200 within 2 s."""
    lat, failed = [], 0
    t0, cpu0 = time.monotonic(), service.cpu_s()
    t_end = t0 + seconds
    with httpx.Client(base_url=service.url, timeout=2.0) as client:
        while time.monotonic() < t_end:
            sent = time.monotonic()
            try:
                ok = client.get("/api/health").status_code == 200
            except httpx.HTTPError:
                ok = False
            lat.append(time.monotonic() - sent)
            failed += not ok
            rss.append(service.rss_mb())
            time.sleep(max(0.0, 1 / hz - (time.monotonic() - sent)))
    ms = np.array(lat) * 1000
    cpu = 100 * (service.cpu_s() - cpu0) / (time.monotonic() - t0)
    return {"p50": float(np.percentile(ms, 50)), "p99": float(np.percentile(ms, 99)), "n": len(ms), "failed": failed,
            "cpu": cpu}


def live_state(service: Service) -> tuple[int, float]:
    sent = time.monotonic()
    body = httpx.get(f"{service.url}/api/live/state", timeout=30).content
    return len(body), (time.monotonic() - sent) * 1000


def run(args: argparse.Namespace) -> str:
    env = {**os.environ, "ARENA_ZENOH_PORT": str(random.randrange(20000, 40000, 20))}
    with tempfile.TemporaryDirectory() as tmp:
        service = Service(Path(tmp), env)
        try:
            time.sleep(3.0)  # warm up
            rss_idle: list[float] = []
            idle = health_latency(service, args.phase, rss_idle)
            browsers = Browsers(service.url, args.sse)
            idle_sse = health_latency(service, args.phase, rss_idle)
            browsers.close()
            idle_state = live_state(service)
            before = float(np.median(rss_idle))

            flooder = subprocess.Popen([sys.executable, __file__, "--publish", str(args.namespaces), "--seconds",
                                        str(2 * args.phase + 4)], stdout=subprocess.PIPE, text=True, env=env)
            time.sleep(4.0)  # the publisher's start and mesh connection
            rss_flood: list[float] = []
            flood = health_latency(service, args.phase, rss_flood)
            flood_state = live_state(service)
            browsers = Browsers(service.url, args.sse)
            rss_flood_sse: list[float] = []
            flood_sse = health_latency(service, args.phase, rss_flood_sse)
            browsers.close()
            sse_bytes = float(np.median(browsers.total))
            sent = json.loads(flooder.communicate(timeout=60)[0].strip().splitlines()[-1])
            time.sleep(5.0)
            rss_after: list[float] = []
            health_latency(service, 3.0, rss_after)
            after = float(np.median(rss_after))
        finally:
            service.close()

    peak = max(rss_flood + rss_flood_sse)
    memory_ok = peak <= 1.10 * before and after <= 1.10 * before
    health_ok = flood["p99"] <= 2 * idle["p99"] and flood_sse["p99"] <= 2 * idle_sse["p99"]
    rate = sent["puts"] / sent["seconds"]
    def latency(h: dict) -> list[str]:
        return [f"{h['p50']:.1f}", f"{h['p99']:.1f}", str(h["failed"]), f"{h['cpu']:.0f}"]

    rows = [
        ["idle", *latency(idle), f"{before:.0f}", "", ""],
        [f"idle, {args.sse} SSE clients", *latency(idle_sse), "", f"{idle_state[0]:,} B in {idle_state[1]:.0f} ms", ""],
        ["flood", *latency(flood), f"{max(rss_flood):.0f} (peak)", f"{flood_state[0]:,} B in {flood_state[1]:.0f} ms", ""],
        [f"flood, {args.sse} SSE clients", *latency(flood_sse), f"{max(rss_flood_sse):.0f} (peak)", "",
         f"{sse_bytes:,.0f} B"],
        ["5 s after", "", "", "", "", f"{after:.0f}", "", ""],
    ]
    verdict = (f"Memory {'meets' if memory_ok else 'misses'} the target (peak {peak:.0f} MB and after {after:.0f} MB "
               f"vs {before:.0f} MB idle, +10 % allowed); health p99 {'meets' if health_ok else 'misses'} the target "
               f"({flood['p99']:.1f} vs {idle['p99']:.1f} ms, with SSE {flood_sse['p99']:.1f} vs {idle_sse['p99']:.1f} "
               "ms, 2x allowed).")
    return (f"## Flood of made-up namespaces (`{COMMAND} --namespaces {args.namespaces} --phase {args.phase:g} "
            f"--sse {args.sse}`)\n\n"
            f"`arena serve --robot tb3_1` (no simulator, SQLite); a separate process publishes agent status and odom "
            f"for {args.namespaces:,} made-up namespaces ({rate:,.0f} messages/s, {sent['rounds']} rounds); "
            f"`/api/health` polled at 20 Hz for {args.phase:g} s per phase.\n\n"
            + table(["phase", "health p50 ms", "health p99 ms", "failed", "service CPU %", "RSS MB",
                     "/api/live/state", "stream per browser"], rows)
            + f"\n\n{verdict}\n")


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--namespaces", type=int, default=50_000)
    p.add_argument("--phase", type=float, default=PHASE_S, help="seconds of each measured phase")
    p.add_argument("--seconds", type=float, default=2 * PHASE_S + 4, help=argparse.SUPPRESS)
    p.add_argument("--sse", type=int, default=10, help="browsers on the live stream in the SSE phases")
    p.add_argument("--publish", type=int, metavar="N", help=argparse.SUPPRESS)  # the flooding process
    p.add_argument("--write", action="store_true", help="record the section in BENCHMARKS.md")
    args = p.parse_args()
    if args.publish:
        publish(args.publish, args.seconds)
        return 0
    section = run(args)
    print(section)
    if args.write:
        write_section("flood", section)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
