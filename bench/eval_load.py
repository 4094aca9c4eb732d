"""The evaluation service under load: 10 robots x 30 Hz of poses over real Zenoh while clients poll the API,
against a bare FastAPI app (the floor) under the same requests in the same run.

Every part is a process of its own: `arena serve` (real uvicorn on loopback, SQLite in a temp dir), the robots
(:mod:`bench.pose_publisher`: every robot's ``tracked_pose`` at ``--hz`` and a 360-beam scan at 5 Hz, with an
agent liveliness token each), the open-loop load generator (:mod:`bench.open_loop`: ``--rps`` GET requests a
second at fixed times over the endpoint mix :data:`PATHS`, latency from each request's due time) and the
floor (:mod:`bench.floor_app`: one trivial route per path, the same uvicorn configuration). Phases, ``--duration``
seconds each (after a 2 s warm-up):

1. floor, robots silent;
2. the service, robots silent;
3. the service, robots publishing, each robot in a running trial (real-arena mode: confirmed at the start,
   then started through the API);
4. floor, robots still publishing (the service stopped: nobody listens, but the machine carries the same
   publisher as in phase 3, right after it).

Targets, computed: the service's p99 in phase 3 at most 2x the floor's p99 in phase 4 (the same request rate
on the same machine load), and no pose missing: for each trial, the poses published from the first stamped
inside the trial's window (its clock start ``t0``, the goal's stamp, to ``t0`` + episode time + paused time,
as the service recorded them) to the last, against the poses stored in its trajectory.

    .venv/bin/python bench/eval_load.py [--duration 60] [--robots 10] [--hz 30] [--rps 100]
"""

from __future__ import annotations

import argparse
import json
import os
import random
import signal
import socket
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
from evaluation.store import Store  # noqa: E402

BENCH = Path(__file__).resolve().parent
PATHS = ["/api/health", "/api/trials?state=running", "/api/sessions", "/api/live/state"]
WARMUP_S = 2.0
LATE_S = 0.010  # a request whose task started this much after its due time was not sent on schedule
RATIO_TARGET = 2.0
EPS = 1e-6  # s: stamps at a window's bounds
SATURATED = (", near all that one interpreter can use (one uvicorn worker, the runner's threads on the same "
             "interpreter lock): requests queue behind each other")


class CpuMeter:
    """CPU time a process used since this was made, as % of one core."""

    def __init__(self, proc: psutil.Process) -> None:
        self.proc = proc
        self.wall, self.cpu = time.monotonic(), self._used()

    def _used(self) -> float:
        t = self.proc.cpu_times()
        return t.user + t.system

    def seconds(self) -> float:
        return self._used() - self.cpu

    def percent(self) -> float:
        return 100 * self.seconds() / (time.monotonic() - self.wall)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_healthy(proc, url: str, what: str) -> None:
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and proc.poll() is None:
        try:
            if httpx.get(f"{url}/api/health", timeout=1).status_code == 200:
                return
        except httpx.HTTPError:
            time.sleep(0.2)
    proc.kill()
    raise SystemExit(f"{what} did not come up on {url}")


def start_service(data_dir: Path, timeout_s: float, extra: list[str] = (), popen=subprocess.Popen):
    """`arena serve` on a free port (``popen``: e.g. ``psutil.Popen`` to read its CPU time); (process, URL)
    once it answers."""
    port = free_port()
    proc = popen([sys.executable, "-m", "arena.cli", "serve", "--port", str(port), "--data-dir",
                  str(data_dir), "--trial-timeout", str(timeout_s), *extra], stdout=subprocess.DEVNULL)
    url = f"http://127.0.0.1:{port}"
    wait_healthy(proc, url, "arena serve")
    return proc, url


def start_floor() -> tuple[psutil.Popen, str]:
    port = free_port()
    proc = psutil.Popen([sys.executable, str(BENCH / "floor_app.py"), "--port", str(port)])
    url = f"http://127.0.0.1:{port}"
    wait_healthy(proc, url, "the floor app")
    return proc, url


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


class Publisher:
    """The robots' process (:mod:`bench.pose_publisher`); :meth:`stop` returns what it wrote."""

    def __init__(self, robots: int, hz: float, out: Path) -> None:
        self.out = out
        self.proc = psutil.Popen([sys.executable, str(BENCH / "pose_publisher.py"), "--robots", str(robots),
                                  "--hz", str(hz), "--out", str(out)], stdout=subprocess.PIPE, text=True)
        if self.proc.stdout.readline().strip() != "ready":
            self.proc.kill()
            raise SystemExit("the pose publisher did not start")

    def stop(self) -> dict:
        self.proc.send_signal(signal.SIGTERM)
        self.proc.wait(30)
        return json.loads(self.out.read_text())


def generate(url: str, rps: float, seconds: float, out: Path) -> dict:
    """Run the open-loop generator against ``url``; its JSON."""
    cmd = [sys.executable, str(BENCH / "open_loop.py"), "--url", url, "--rps", str(rps), "--seconds", str(seconds),
           "--warmup", str(WARMUP_S), "--out", str(out)]
    for path in PATHS:
        cmd += ["--path", path]
    subprocess.run(cmd, check=True, timeout=seconds + WARMUP_S + 120)
    return json.loads(out.read_text())


def phase(name: str, server: psutil.Process, url: str, args, tmp: Path, publisher: Publisher | None = None) -> dict:
    """One phase: the generator against ``url`` for ``args.duration`` s; latency figures and CPU shares."""
    load = os.getloadavg()[0]
    meters = {"server": CpuMeter(server)}
    if publisher is not None:
        meters["publisher"] = CpuMeter(publisher.proc)
    result = generate(url, args.rps, args.duration, tmp / f"{name}.json")
    requests = np.array(result["requests"], dtype=np.float64).reshape(-1, 4)
    lat, lag = requests[:, 2] * 1000, requests[:, 1]
    out = {"name": name, "load": load, "n": len(requests), "p50": float(np.percentile(lat, 50)),
           "p99": float(np.percentile(lat, 99)), "max": float(lat.max()), "errors": int((requests[:, 3] != 200).sum()),
           "error_kinds": {**{f"HTTP {int(k)}": int(v) for k, v in zip(*np.unique(requests[requests[:, 3] > 0, 3],
                                                                               return_counts=True)) if k != 200},
                           **result["errors"]},
           "late": int((lag > LATE_S).sum()), "lag_p99": float(np.percentile(lag, 99) * 1000),
           "generator_cpu": 100 * result["cpu_s"] / result["wall_s"],
           "server_cpu_s": meters["server"].seconds(), "sent": len(requests) + int(WARMUP_S * args.rps)}
    out.update({f"{k}_cpu": m.percent() for k, m in meters.items()})
    print(f"{name}: n={out['n']} p50={out['p50']:.1f} p99={out['p99']:.1f} max={out['max']:.1f} ms, "
          f"errors {out['errors']}, late sends {out['late']}, load {load:.2f}", flush=True)
    return out


def count_missing(db_url: str, trials: dict[str, int], sent: dict[str, list[float]]) -> dict:
    """Per trial, the poses published from the first inside its window to the last vs those stored (read from
    the service's database once it has stopped)."""
    store = Store.open(db_url)
    published = missing = refused = 0
    length = 0.0
    endings: Counter[str] = Counter()
    try:
        for ns, trial_id in trials.items():
            trial = store.get_trial(trial_id)
            t0 = store.message_times(trial_id, "goal_pose")[0][0]
            t_end = t0 + (trial.episode_time or 0.0) + (trial.paused_time or 0.0)
            events = store.events(trial_id=trial_id)
            finished = next(e for e in events if e.kind == "trial_finished")
            endings[finished.detail.get("reason", trial.outcome.value)] += 1
            window = [t for t in sent[ns] if t0 - EPS <= t <= t_end + EPS]
            stored = {s.t for s in store.trajectory(trial_id, "tracker")}
            published += len(window)
            lost = set(window) - stored
            missing += len(lost)
            refused += sum(e.kind == "pose_refused" and e.detail.get("source") == "tracker" and e.detail.get("t") in lost
                           for e in events)
            length += t_end - t0
    finally:
        store.close()
    return {"published": published, "missing": missing, "refused": refused, "mean_s": length / len(trials),
            "endings": ", ".join(f"{n} {reason}" for reason, n in endings.most_common())}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--duration", type=float, default=60.0, help="seconds of each phase, after its warm-up (default 60)")
    ap.add_argument("--robots", type=int, default=10)
    ap.add_argument("--hz", type=float, default=30.0, help="poses per robot per second (default 30)")
    ap.add_argument("--rps", type=float, default=100.0, help="API requests per second (default 100)")
    args = ap.parse_args()
    load_start = os.getloadavg()
    os.environ["ARENA_ZENOH_PORT"] = str(random.randrange(20000, 40000, 20))  # a mesh of our own
    names = [f"tb3_{i + 1}" for i in range(args.robots)]
    began = time.monotonic()
    with tempfile.TemporaryDirectory() as tmpdir:
        tmp = Path(tmpdir)
        floor, floor_url = start_floor()
        try:
            phases = [phase("floor, robots silent", floor, floor_url, args, tmp)]
            service = run_service(args, tmp, names, phases)
            try:
                phases.append(phase(f"floor, {args.robots} robots x {args.hz:g} Hz", floor, floor_url, args, tmp,
                                    service["robots"]))
            finally:
                published = service["robots"].stop()
        finally:
            floor.terminate()
            floor.wait(30)
        stored = count_missing(f"sqlite:///{tmp / 'arena.db'}", service["trials"], published["sent"])
    report(args, phases, stored, published["late_ticks"], service["rss"], service["rss_loaded"], load_start,
           time.monotonic() - began)


def run_service(args, tmp: Path, names: list[str], phases: list[dict]) -> dict:
    """Phases 2 and 3 (appended to ``phases``), the service stopped after them; the robots are left publishing.
    Returns the robots, the trials and the service's RSS samples (MiB, one a second; ``rss_loaded``: the index
    at which the trials had started)."""
    server, url = start_service(tmp, timeout_s=args.duration * 10 + 100, popen=psutil.Popen)
    rss: list[float] = []
    sampling = threading.Event()

    def sample_rss() -> None:
        while not sampling.wait(1.0):
            rss.append(server.memory_info().rss / 2**20)

    sampler = threading.Thread(target=sample_rss)
    sampler.start()
    robots = None
    try:
        token = (tmp / "token").read_text().strip()
        api = httpx.Client(base_url=url, headers={"Authorization": f"Bearer {token}"}, timeout=30)
        phases.append(phase("service, robots silent", server, url, args, tmp))
        robots = Publisher(args.robots, args.hz, tmp / "sent.json")
        trials = start_trials(api, names)
        rss_loaded = len(rss)
        phases.append(phase(f"service, {args.robots} robots x {args.hz:g} Hz", server, url, args, tmp, robots))
        for trial_id in trials.values():
            api.post(f"/api/trials/{trial_id}/abort", json={"operator": "bench", "reason": "end of benchmark"})
    except BaseException:
        if robots is not None:
            robots.stop()
        raise
    finally:
        sampling.set()
        sampler.join()
        server.terminate()
        server.wait(30)
    return {"robots": robots, "trials": trials, "rss": rss, "rss_loaded": rss_loaded}


def cpu_ms(phase: dict) -> float:
    """The server's CPU milliseconds per request of a phase (warm-up included)."""
    return 1000 * phase["server_cpu_s"] / phase["sent"]


def report(args, phases, stored, late_ticks, rss, rss_loaded, load_start, took) -> None:
    floor_quiet, idle, loaded, floor_loaded = phases
    ratio = loaded["p99"] / floor_loaded["p99"]
    met = ratio <= RATIO_TARGET and stored["missing"] == 0
    rows = [[p["name"], p["n"], f"{p['p50']:.1f}", f"{p['p99']:.1f}", f"{p['max']:.1f}", p["errors"], p["late"],
             f"{p['server_cpu']:.0f}", f"{p['generator_cpu']:.0f}",
             f"{p['publisher_cpu']:.0f}" if "publisher_cpu" in p else "–", f"{p['load']:.2f}"] for p in phases]
    warm = rss[min(rss_loaded, len(rss) - 1)]
    errors = "; ".join(p["name"] + ": " + ", ".join(f"{n} {kind}" for kind, n in p["error_kinds"].items())
                       for p in phases if p["error_kinds"])
    body = "\n".join([
        "## Evaluation service under load (`evaluation/runner.py`, `evaluation/trial_writer.py`)",
        "",
        f"Command: `.venv/bin/python bench/eval_load.py --duration {args.duration:g} --robots {args.robots} "
        f"--hz {args.hz:g} --rps {args.rps:g}` ({took / 60:.1f} min). Machine load average at the start: "
        f"{load_start[0]:.2f} / {load_start[1]:.2f} / {load_start[2]:.2f} (1 / 5 / 15 min) on {os.cpu_count()} cores.",
        "",
        f"Compared: `arena serve` (one uvicorn worker, SQLite, real-arena mode) against the floor, a bare FastAPI "
        f"app with one trivial route per path served with the same uvicorn configuration (`bench/floor_app.py`), "
        f"both under the same open-loop requests: {args.rps:g} GET/s at fixed times cycling through "
        f"{', '.join(f'`{p}`' for p in PATHS)}, from a generator in its own process (`bench/open_loop.py`), each "
        f"latency counted from the request's due time, so a stall is charged to every request it delays. The "
        f"robots ({args.robots} x `tracked_pose` at {args.hz:g} Hz and 360-beam scans at 5 Hz over real Zenoh, "
        f"`bench/pose_publisher.py`) are a third process; with the service, each robot runs a trial throughout. "
        f"{args.duration:g} s a phase after a {WARMUP_S:g} s warm-up. Absolute latencies include waiting for a core on "
        f"this shared {os.cpu_count()}-core machine (server, generator and publisher share it with whatever else "
        f"runs), which is why the targets are ratios against the floor measured in the same run, on the same "
        f"machine load (phase 4 runs right after phase 3, with the same publisher).",
        "",
        table(["phase", "requests", "p50 (ms)", "p99 (ms)", "max (ms)", "errors",
               f"sent > {LATE_S * 1000:g} ms late", "server CPU (% of a core)", "generator CPU", "publisher CPU",
               "load avg (1 min) at phase start"], rows),
        "",
        f"- **service p99 under load / floor p99 under the same load: {ratio:.2f}x** (target <= {RATIO_TARGET:g}x: "
        f"**{'met' if ratio <= RATIO_TARGET else 'missed'}**); against the floor with the robots silent: "
        f"{loaded['p99'] / floor_quiet['p99']:.2f}x",
        f"- service p99 idle / floor p99 idle: {idle['p99'] / floor_quiet['p99']:.2f}x (for information)",
        f"- where the service's CPU goes: {cpu_ms(idle):.1f} ms of CPU a request with the robots silent against the "
        f"floor's {cpu_ms(floor_quiet):.1f} ms (authentication, strict query checks, database reads, larger answers); "
        f"the robots' poses and scans add {loaded['server_cpu'] - idle['server_cpu']:.0f} % of a core (phase 3 minus "
        f"phase 2), on the same interpreter as the requests; under load the service used "
        f"{loaded['server_cpu']:.0f} % of a core{SATURATED if loaded['server_cpu'] >= 85 else ''}",
        f"- poses published inside the trials' windows: {stored['published']:,} ({args.robots} trials of "
        f"{stored['mean_s']:.0f} s on average; "
        f"publisher ticks late by more than a period: {late_ticks}); missing from the stored trajectories: "
        f"**{stored['missing']}**, of which refused by the pose trust gate (logged in the trial's events): "
        f"{stored['refused']} (target 0: **{'met' if stored['missing'] == 0 else 'missed'}**). A trial's window "
        f"runs from its clock start (the stamp of the goal it sent) to its end (start + episode time + paused "
        f"time), as the service recorded them, not from its stored samples",
        f"- how the trials ended: {stored['endings']} (operator_abort: stopped by the benchmark at the end)",
        f"- service RSS: {warm:.0f} MiB as the trials started, {rss[-1]:.0f} MiB at the end "
        f"({rss[-1] - warm:+.1f} MiB), most {max(rss):.0f} MiB; running trials keep their path and live trail in "
        "memory until they end (bounded by the trial timeout and 20,000 trail points per robot)",
        f"- errors: {errors or 'none'}",
        f"- requests not sent on schedule (the generator's task started over {LATE_S * 1000:g} ms late): "
        f"{sum(p['late'] for p in phases)} of {sum(p['n'] for p in phases):,}",
        f"- all targets: **{'met' if met else 'missed'}**",
    ])
    print(body)
    write_section("eval_load", body)


if __name__ == "__main__":
    main()
