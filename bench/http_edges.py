"""The evaluation service's HTTP edge under a slowloris-style attack and a huge POST (issue 15).

`arena serve --no-runner` runs as its own process under an open-file limit of ``--server-nofile`` (1024, the
common default; the client raises only its own limit to hold its sockets). Figures:

- ``/api/health`` latency p50 / p99 / max and failures (no answer within 5 s), each request on a fresh
  connection: idle, while ``--sockets`` idle connections are held open (any the server closes are opened
  again), and while as many sockets send a request head one byte every 2 s;
- the server's resident memory (RSS) before and at its peak during one ``--post-mb`` MB POST without the
  token, once with Content-Length and once streamed (chunked), and what it answered.

``--against REV`` runs the same against an earlier revision (a git worktree) after the current tree.

    .venv/bin/python bench/http_edges.py [--sockets 1000] [--requests 200] [--post-mb 100] [--against REV]
"""

from __future__ import annotations

import argparse
import os
import resource
import socket
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from contextlib import contextmanager
from pathlib import Path

import httpx
import psutil

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from bench.report import table, write_section  # noqa: E402

TIMEOUT_S = 5.0


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@contextmanager
def service(tree: Path, nofile: int):
    """`arena serve` from ``tree`` under ``ulimit -n nofile``; yields (base URL, its psutil.Process)."""
    port, data = free_port(), tempfile.mkdtemp(prefix="http-edges-")
    argv = [sys.executable, "-m", "arena.cli", "serve", "--no-runner", "--port", str(port), "--data-dir", data]
    proc = subprocess.Popen(["bash", "-c", f'ulimit -n {nofile} && exec "$@"', "serve", *argv], cwd=tree,
                            env={**os.environ, "PYTHONPATH": str(tree)}, stdout=subprocess.DEVNULL,
                            stderr=open(Path(data) / "stderr.log", "w"))
    url = f"http://127.0.0.1:{port}"
    try:
        deadline = time.monotonic() + 60
        while not answers(url):
            if time.monotonic() > deadline or proc.poll() is not None:
                raise RuntimeError(f"arena serve did not start: {(Path(data) / 'stderr.log').read_text()[-2000:]}")
            time.sleep(0.2)
        yield url, psutil.Process(proc.pid), Path(data) / "stderr.log"
    finally:
        proc.terminate()
        proc.wait(timeout=20)


def answers(url: str) -> bool:
    try:
        return httpx.get(url + "/api/health", timeout=1).status_code == 200
    except httpx.HTTPError:
        return False


def health_latencies(url: str, n: int) -> tuple[list[float], int]:
    """Seconds per /api/health on a fresh connection each, and how many got no 200 within TIMEOUT_S (the
phase ends at the tenth)."""
    times, failed = [], 0
    client = httpx.Client(timeout=TIMEOUT_S, limits=httpx.Limits(max_keepalive_connections=0))
    for _ in range(n):
        start = time.perf_counter()
        try:
            ok = client.get(url + "/api/health").status_code == 200
        except httpx.HTTPError:
            ok = False
        times.append(time.perf_counter() - start)
        failed += not ok
        if failed >= 10:  # starved: stop before minutes of timeouts
            break
        time.sleep(0.02)
    client.close()
    return times, failed


class Attackers:
    """``n`` sockets held open against ``url`` (reopened when the server closes one); ``slow``: each sends a
    request head one byte every 2 s."""

    def __init__(self, url: str, n: int, slow: bool) -> None:
        host, port = url.removeprefix("http://").split(":")
        self.address, self.slow = (host, int(port)), slow
        self.sockets: list[socket.socket | None] = [None] * n
        self.reopened = self.refused = 0
        self._stop = threading.Event()
        for i in range(n):
            self._open(i)
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _open(self, i: int) -> None:
        try:
            s = socket.create_connection(self.address, timeout=2)
            s.setblocking(False)
            if self.slow:
                s.send(b"GET /api/health HTTP/1.1\r\nHost: 127.0.0.1\r\n")
            self.sockets[i] = s
        except OSError:
            self.sockets[i] = None
            self.refused += 1

    def _closed(self, s: socket.socket | None) -> bool:
        if s is None:
            return True
        try:
            return s.recv(4096) == b""
        except BlockingIOError:
            return False
        except OSError:
            return True

    def _run(self) -> None:
        while not self._stop.wait(2.0):
            for i, s in enumerate(self.sockets):
                if self._closed(s):
                    if s is not None:
                        s.close()
                    self.reopened += 1
                    self._open(i)
                elif self.slow:
                    try:
                        s.send(b"X")
                    except OSError:
                        pass

    def close(self) -> None:
        self._stop.set()
        self._thread.join()
        for s in self.sockets:
            if s is not None:
                s.close()


def rss_during_post(url: str, server: psutil.Process, megabytes: int, chunked: bool) -> tuple[float, float, str]:
    """(RSS MB before, peak RSS MB during, the answer) for one POST of ``megabytes`` MB without the token."""
    peak, done = [server.memory_info().rss], threading.Event()
    before = peak[0]

    def sample() -> None:
        while not done.is_set():
            peak[0] = max(peak[0], server.memory_info().rss)
            time.sleep(0.01)

    sampler = threading.Thread(target=sample, daemon=True)
    sampler.start()
    block = b"x" * (1 << 20)
    body = (block for _ in range(megabytes)) if chunked else block * megabytes
    try:
        r = httpx.post(url + "/api/sessions", content=body, headers={"Content-Type": "application/json"}, timeout=120)
        answer = f"{r.status_code} {r.reason_phrase}"
    except httpx.HTTPError as exc:
        answer = f"{type(exc).__name__}"
    time.sleep(0.3)
    done.set()
    sampler.join()
    return before / 2**20, peak[0] / 2**20, answer


def measure(tree: Path, args) -> tuple[list[list[object]], list[list[object]]]:
    rows, memory = [], []
    with service(tree, args.server_nofile) as (url, server, log):
        for label, attack in [("idle", None), (f"{args.sockets} idle sockets", False),
                              (f"{args.sockets} slow-header sockets", True)]:
            attackers = Attackers(url, args.sockets, attack) if attack is not None else None
            time.sleep(1.0)
            try:
                times, failed = health_latencies(url, args.requests)
            finally:
                closed = attackers.reopened if attackers else 0
                if attackers:
                    attackers.close()
            ms = sorted(1000 * t for t in times)
            rows.append([label, f"{statistics.median(ms):.1f}", f"{ms[int(0.99 * (len(ms) - 1))]:.1f}",
                         f"{ms[-1]:.0f}", f"{failed}/{len(ms)}", closed])
            time.sleep(1.0)
        for chunked in (False, True):
            before, peak, answer = rss_during_post(url, server, args.post_mb, chunked)
            memory.append(["chunked" if chunked else "Content-Length", f"{before:.0f}", f"{peak:.0f}",
                           f"{peak - before:+.0f}", answer])
        tracebacks = log.read_text().count("Too many open files")
    rows.append(["'Too many open files' lines in the server log", "", "", "", "", tracebacks])
    return rows, memory


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--sockets", type=int, default=1000)
    p.add_argument("--requests", type=int, default=200, help="/api/health requests per phase")
    p.add_argument("--post-mb", type=int, default=100)
    p.add_argument("--server-nofile", type=int, default=1024, help="the server's open-file limit (ulimit -n)")
    p.add_argument("--against", metavar="REV", help="also measure this earlier revision (git worktree)")
    p.add_argument("--no-write", action="store_true", help="print the section only, leave BENCHMARKS.md as it is")
    args = p.parse_args()
    soft, hard = resource.getrlimit(resource.RLIMIT_NOFILE)
    resource.setrlimit(resource.RLIMIT_NOFILE, (max(soft, min(hard, 2 * args.sockets + 256)), hard))  # client only

    trees = [("this tree", REPO)]
    worktree = None
    if args.against:
        worktree = Path(tempfile.mkdtemp(prefix="http-edges-rev-")) / "tree"
        subprocess.run(["git", "worktree", "add", "--detach", str(worktree), args.against], cwd=REPO, check=True,
                       capture_output=True)
        trees.append((args.against, worktree))
    sections = []
    try:
        for name, tree in trees:
            rows, memory = measure(tree, args)
            sections.append(f"**{name}**\n\n" + table(
                ["/api/health, fresh connection each", "p50 ms", "p99 ms", "max ms", "failed", "sockets closed by the server"],
                rows) + "\n\n" + table([f"{args.post_mb} MB POST without the token", "RSS before MB", "RSS peak MB",
                                        "growth MB", "answer"], memory))
    finally:
        if worktree is not None:
            subprocess.run(["git", "worktree", "remove", "--force", str(worktree)], cwd=REPO, capture_output=True)
    command = "    .venv/bin/python bench/http_edges.py" + "".join(
        f" --{k.replace('_', '-')} {v}" for k, v in vars(args).items() if v not in (None, False, True))
    body = ("## HTTP edge: idle and slow sockets, a huge POST\n\n"
            f"`arena serve --no-runner` under `ulimit -n {args.server_nofile}`; `/api/health` timed on a fresh "
            f"connection per request (failed: no 200 within {TIMEOUT_S:g} s) while {args.sockets} sockets are held "
            "open (reopened when the server closes them), then the server's RSS during one POST without the "
            "token.\n\n" + command + "\n\n" + "\n\n".join(sections))
    print(body)
    if not args.no_write:
        write_section("http_edges", body)


if __name__ == "__main__":
    main()
