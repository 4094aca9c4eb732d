"""The evaluation service under load: 10 robots x 30 Hz of poses over real Zenoh while clients poll the API.

`arena serve` runs as its own process (real uvicorn on loopback, SQLite in a temp dir). This process plays
the robots: one Zenoh session publishing every robot's ``tracked_pose`` at ``--hz`` and a 360-beam scan at
5 Hz, with an agent liveliness token each. Every robot runs a trial (real-arena mode: confirmed at the
start, then started through the API) for the whole run, while ``--rps`` GET requests per second hit the
API (health, running trials, sessions, live state). Figures:

- poses published during each trial vs stored in its trajectory (none may be missing);
- API latency p50 / p99 / max, idle (baseline, robots silent) and under load (median of 10 s windows);
- the server's resident memory (RSS) after warm-up and at the end.

    .venv/bin/python bench/eval_load.py [--duration 60] [--robots 10] [--hz 30] [--rps 100]
"""

from __future__ import annotations

import argparse
import os
import random
import socket
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from collections import Counter
from pathlib import Path

import httpx
import numpy as np
import psutil

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from bench.report import table, write_section  # noqa: E402
from wire import codecs, keys  # noqa: E402
from wire.session import open_session  # noqa: E402

PATHS = ["/api/health", "/api/trials?state=running", "/api/sessions", "/api/live/state"]
WINDOW_S = 10.0


class Robots:
    """Publishes every robot's poses (near the spawn, inside the start tolerance) and scans; remembers the
    stamps it sent as they come out of the wire (CDR nanoseconds)."""

    def __init__(self, names: list[str], hz: float) -> None:
        self.names, self.period = names, 1.0 / hz
        self.session = open_session()
        self.tokens = [self.session.liveliness().declare_token(keys.agent_alive(ns)) for ns in names]
        self.pubs = {ns: (self.session.declare_publisher(keys.tracked_pose(ns)),
                          self.session.declare_publisher(keys.scan(ns))) for ns in names}
        self.sent: dict[str, list[float]] = {ns: [] for ns in names}
        self.late = 0  # ticks that started more than one period late
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        scan = np.full(360, 1.0, dtype=np.float32)
        start, tick = time.monotonic(), 0
        while not self._stop.is_set():
            t = time.time()
            for i, ns in enumerate(self.names):
                x, y = 0.05 * np.cos(t + i), 0.05 * np.sin(t + i)
                pose_pub, scan_pub = self.pubs[ns]
                pose_pub.put(codecs.encode_pose_stamped(x, y, 0.0, t))
                self.sent[ns].append(codecs.seconds(codecs.stamp(t)))
                if tick % 6 == 0:
                    scan_pub.put(codecs.encode_scan(scan, t))
            tick += 1
            delay = start + tick * self.period - time.monotonic()
            if delay < -self.period:
                self.late += 1
            time.sleep(max(0.0, delay))

    def close(self) -> None:
        self._stop.set()
        self._thread.join()
        self.session.close()


def poll(url: str, rps: float, seconds: float, workers: int = 4) -> list[tuple[float, float, int]]:
    """GET the API at ``rps`` requests per second in total for ``seconds``: (time, latency s, status)."""
    results: list[tuple[float, float, int]] = []
    lock = threading.Lock()
    t0 = time.monotonic()

    def worker(k: int) -> None:
        period = workers / rps
        with httpx.Client(base_url=url, timeout=10) as client:
            n = 0
            while (due := t0 + k / rps + n * period) < t0 + seconds:
                time.sleep(max(0.0, due - time.monotonic()))
                sent = time.monotonic()
                status = client.get(PATHS[(k + n) % len(PATHS)]).status_code
                with lock:
                    results.append((sent - t0, time.monotonic() - sent, status))
                n += 1

    threads = [threading.Thread(target=worker, args=(k,)) for k in range(workers)]
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    return results


def latency_ms(results) -> dict[str, float]:
    lat = np.array([r[1] for r in results]) * 1000
    windows = [lat[[int(r[0] // WINDOW_S) == w for r in results]] for w in range(int(max(r[0] for r in results) // WINDOW_S) + 1)]
    p99s = [float(np.percentile(w, 99)) for w in windows if len(w) >= 50]
    return {"n": len(lat), "p50": float(np.percentile(lat, 50)), "p99": float(np.percentile(lat, 99)),
            "max": float(lat.max()), "p99_windows": statistics.median(p99s) if p99s else float(np.percentile(lat, 99)),
            "errors": sum(r[2] != 200 for r in results)}


class CpuMeter:
    """CPU time a process used since this was made, as % of one core."""

    def __init__(self, proc: psutil.Process) -> None:
        self.proc = proc
        self.wall, self.cpu = time.monotonic(), self._used()

    def _used(self) -> float:
        t = self.proc.cpu_times()
        return t.user + t.system

    def percent(self) -> float:
        return 100 * (self._used() - self.cpu) / (time.monotonic() - self.wall)


def start_service(data_dir: Path, timeout_s: float, extra: list[str] = (), popen=subprocess.Popen):
    """`arena serve` on a free port (``popen``: e.g. ``psutil.Popen`` to read its CPU time); (process, URL)
    once it answers."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    proc = popen([sys.executable, "-m", "arena.cli", "serve", "--port", str(port), "--data-dir",
                  str(data_dir), "--trial-timeout", str(timeout_s), *extra], stdout=subprocess.DEVNULL)
    url = f"http://127.0.0.1:{port}"
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and proc.poll() is None:
        try:
            if httpx.get(f"{url}/api/health", timeout=1).status_code == 200:
                return proc, url
        except httpx.HTTPError:
            time.sleep(0.2)
    proc.kill()
    raise SystemExit(f"arena serve did not come up on {url}")


def start_trials(api: httpx.Client, names: list[str]) -> dict[str, int]:
    """A session per robot, confirmed at the start, its first trial started: robot -> trial id."""
    trials = {}
    for ns in names:
        session = api.post("/api/sessions", json={"name": f"load {ns}", "world": "stage1", "algorithm": "ddqn",
                                                  "robot_namespace": ns, "trials_per_goal": 1}).json()
        deadline = time.monotonic() + 30
        while api.post(f"/api/sessions/{session['id']}/confirm-start", json={"operator": "bench"}).status_code != 201:
            if time.monotonic() > deadline:
                raise SystemExit(f"the service never saw robot {ns}")
            time.sleep(0.2)
        answer = api.post(f"/api/sessions/{session['id']}/trials", json={"operator": "bench"})
        answer.raise_for_status()
        trials[ns] = answer.json()["id"]
    return trials


def count_stored(api: httpx.Client, trials: dict[str, int], sent: dict[str, list[float]]) -> tuple[int, int, str]:
    """(poses published while the trials ran, of those missing from the stored trajectories, how they ended)."""
    published = missing = 0
    endings: Counter[str] = Counter()
    for ns, trial_id in trials.items():
        events = api.get(f"/api/trials/{trial_id}/events").json()
        endings[next(e["detail"]["reason"] for e in events if e["kind"] == "trial_finished")] += 1
        stored = [s["t"] for s in api.get(f"/api/trials/{trial_id}/trajectory", params={"source": "tracker"}).json()]
        window = [t for t in sent[ns] if stored[0] <= t <= stored[-1]]
        published += len(window)
        missing += len(set(window) - set(stored))
    return published, missing, ", ".join(f"{n} {reason}" for reason, n in endings.most_common())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--duration", type=float, default=60.0, help="seconds of full load (default 60)")
    ap.add_argument("--robots", type=int, default=10)
    ap.add_argument("--hz", type=float, default=30.0, help="poses per robot per second (default 30)")
    ap.add_argument("--rps", type=float, default=100.0, help="API requests per second (default 100)")
    args = ap.parse_args()
    os.environ["ARENA_ZENOH_PORT"] = str(random.randrange(20000, 40000, 20))  # a mesh of our own
    names = [f"tb3_{i + 1}" for i in range(args.robots)]
    with tempfile.TemporaryDirectory() as tmp:
        server, url = start_service(Path(tmp), timeout_s=args.duration * 10 + 100)
        try:
            token = (Path(tmp) / "token").read_text().strip()
            api = httpx.Client(base_url=url, headers={"Authorization": f"Bearer {token}"}, timeout=30)
            server_proc = psutil.Process(server.pid)
            cpu = CpuMeter(server_proc)
            baseline = latency_ms(poll(url, args.rps, max(5.0, args.duration / 6)))
            baseline["cpu"] = cpu.percent()
            robots = Robots(names, args.hz)
            trials = start_trials(api, names)
            rss: list[float] = []
            sampler_stop = threading.Event()

            def sample_rss() -> None:
                while not sampler_stop.wait(1.0):
                    rss.append(server_proc.memory_info().rss / 2**20)

            sampler = threading.Thread(target=sample_rss)
            sampler.start()
            cpu = CpuMeter(server_proc)
            load = latency_ms(poll(url, args.rps, args.duration))
            load["cpu"] = cpu.percent()
            sampler_stop.set()
            sampler.join()
            for trial_id in trials.values():
                api.post(f"/api/trials/{trial_id}/abort", json={"operator": "bench", "reason": "end of benchmark"})
            robots.close()
            published, missing, endings = count_stored(api, trials, robots.sent)
        finally:
            server.terminate()
            server.wait(30)
    report(args, baseline, load, (published, missing, endings), rss, robots.late)


def report(args, baseline, load, stored, rss, late) -> None:
    published, missing, endings = stored
    warm = rss[max(0, len(rss) // 10)]
    rows = [["idle (robots silent)", baseline["n"], f"{baseline['p50']:.1f}", f"{baseline['p99']:.1f}", "–",
             f"{baseline['max']:.1f}", baseline["errors"], f"{baseline['cpu']:.0f}"],
            [f"{args.robots} robots x {args.hz:g} Hz", load["n"], f"{load['p50']:.1f}", f"{load['p99']:.1f}",
             f"{load['p99_windows']:.1f}", f"{load['max']:.1f}", load["errors"], f"{load['cpu']:.0f}"]]
    body = "\n".join([
        "## Evaluation service under load (`evaluation/runner.py`, `evaluation/trial_writer.py`)",
        "",
        f"`arena serve` (uvicorn, SQLite, real-arena mode) with {args.robots} robots publishing `tracked_pose` at "
        f"{args.hz:g} Hz (and 360-beam scans at 5 Hz) over real Zenoh for {args.duration:g} s, each robot in a running "
        f"trial, while {args.rps:g} GET requests/s poll the API ({', '.join(f'`{p}`' for p in PATHS)}). "
        "Targets: no pose missing from the stored trajectories, API p99 < 50 ms, RSS flat.",
        "",
        table(["phase", "requests", "p50 (ms)", "p99 (ms)", f"median p99 of {WINDOW_S:g} s windows (ms)",
               "max (ms)", "errors", "server CPU (% of a core)"], rows),
        "",
        f"- poses published during the trials: {published:,} (of {args.robots * args.hz * args.duration:,.0f} "
        f"planned; publisher ticks late by more than a period: {late}); missing from the store: **{missing}**",
        f"- how the trials ended: {endings} (operator_abort: stopped by the benchmark at the end; no_pose: the "
        "publisher stalled for more than 0.5 s, which interrupts a trial by design)",
        f"- API p99 under load / idle: **{load['p99'] / baseline['p99']:.2f}x**; "
        f"target p99 < 50 ms: **{'met' if load['p99'] < 50 else 'missed'}**",
        f"- server RSS: {warm:.0f} MiB after warm-up, {rss[-1]:.0f} MiB at the end "
        f"({rss[-1] - warm:+.1f} MiB, {100 * (rss[-1] - warm) / warm:+.1f} %); running trials keep their path "
        "and live trail in memory until they end (bounded by the trial timeout and 20,000 trail points per robot)",
        f"- machine load average (1 min) at the end: {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores: the "
        "service, this load generator and whatever else runs share them, so absolute latencies include waiting "
        "for a core; the ratio to the idle phase of the same run is the service's own cost",
        "",
        f"Command: `.venv/bin/python bench/eval_load.py --duration {args.duration:g} --robots {args.robots} "
        f"--hz {args.hz:g} --rps {args.rps:g}`",
    ])
    print(body)
    write_section("eval_load", body)


if __name__ == "__main__":
    main()
