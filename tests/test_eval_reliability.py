"""``arena serve`` killed with SIGKILL in the middle of a trial loses nothing it acknowledged.

A real uvicorn subprocess serves the SQLite store; the test plays the runner through the store (a
finished trial, a running one with samples) while an operator keeps posting through the API. After
``kill -9`` and a restart: finished trials are intact, the running trial is interrupted, every write the
API acknowledged is there, and the session goes on.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import httpx
import pytest
from helpers import free_port

from arena.processes import terminate
from evaluation.models import Outcome
from evaluation.schemas import Pose, Sample, Slot
from evaluation.store import Store


def listening_addresses(port: int) -> set[str]:
    """Local addresses with a TCP socket listening on ``port`` (from /proc/net/tcp, hex little-endian)."""
    found = set()
    for line in Path("/proc/net/tcp").read_text().splitlines()[1:]:
        local, state = line.split()[1], line.split()[3]
        host, hex_port = local.split(":")
        if state == "0A" and int(hex_port, 16) == port:
            found.add(socket.inet_ntoa(bytes.fromhex(host)[::-1]))
    return found


class Server:
    """``arena serve --no-runner`` on a free loopback port, its output in a log file."""

    def __init__(self, data_dir: Path, name: str) -> None:
        self.port = free_port()
        self.log = data_dir.parent / f"{name}.log"
        cmd = [sys.executable, "-m", "arena.cli", "serve", "--port", str(self.port), "--data-dir", str(data_dir), "--no-runner"]
        with self.log.open("wb") as out:
            self.proc = subprocess.Popen(cmd, stdout=out, stderr=subprocess.STDOUT)
        self.url = f"http://127.0.0.1:{self.port}"
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                pytest.fail(f"arena serve exited with {self.proc.returncode}:\n{self.output()}")
            try:
                if httpx.get(f"{self.url}/api/health", timeout=1).status_code == 200:
                    return
            except httpx.TransportError:
                time.sleep(0.2)
        self.stop()
        pytest.fail(f"arena serve did not answer within 60 s:\n{self.output()}")

    def output(self) -> str:
        return self.log.read_text(errors="replace")

    def stop(self) -> None:
        terminate(self.proc, grace=15)


def test_kill_9_mid_trial_keeps_finished_trials_and_interrupts_the_running_one(tmp_path):
    data = tmp_path / "data"
    first = Server(data, "first")
    try:
        assert listening_addresses(first.port) == {"127.0.0.1"}  # loopback only by default
        token = (data / "token").read_text().strip()
        assert token in first.output()  # printed at first start
        auth = {"Authorization": f"Bearer {token}"}
        sid = httpx.post(f"{first.url}/api/sessions", json={"name": "crash", "world": "stage2", "algorithm": "ddqn"},
                         headers=auth).json()["id"]

        store = Store.open(f"sqlite:///{data / 'arena.db'}")  # the runner's side, through the store
        done = store.create_trial(sid, Slot(goal_index=0, repetition=0), Pose(x=0, y=0))
        for batch in range(3):
            store.append_samples(done.id, [Sample(1000.0 + batch + 0.1 * i, 0.01 * i, 0.0, 0.0) for i in range(10)])
        store.finish_trial(done.id, "success", episode_time=12.5)
        running = store.create_trial(sid, Slot(goal_index=1, repetition=0), Pose(x=0, y=0))
        store.append_samples(running.id, [Sample(2000.0 + 0.1 * i, 0.0, -0.01 * i, 0.0) for i in range(20)])

        acknowledged: list[int] = []
        stop = threading.Event()

        def operator() -> None:
            with httpx.Client(base_url=first.url, headers=auth, timeout=5) as http:
                while not stop.is_set():
                    try:
                        r = http.post(f"/api/sessions/{sid}/confirm-start", json={"operator": "ana"})
                    except httpx.TransportError:
                        return  # the server is gone
                    if r.status_code == 201:
                        acknowledged.append(r.json()["id"])

        writer = threading.Thread(target=operator)
        writer.start()
        while len(acknowledged) < 5 and writer.is_alive():
            time.sleep(0.05)
        os.kill(first.proc.pid, signal.SIGKILL)
        first.proc.wait(timeout=10)
        stop.set()
        writer.join(timeout=10)
        assert len(acknowledged) >= 5
    finally:
        first.stop()

    second = Server(data, "second")
    try:
        assert token not in second.output()  # printed once only
        api = httpx.Client(base_url=second.url, headers=auth, timeout=10)
        kept = api.get(f"/api/trials/{done.id}").json()
        assert (kept["outcome"], kept["episode_time"]) == ("success", 12.5)
        assert len(api.get(f"/api/trials/{done.id}/trajectory").json()) == 30
        assert api.get(f"/api/trials/{running.id}").json()["outcome"] == "interrupted"
        assert len(api.get(f"/api/trials/{running.id}/trajectory").json()) == 20
        assert api.get("/api/health").json()["running_trials"] == []
        logged = {e["id"] for e in api.get(f"/api/sessions/{sid}/events").json()}
        assert set(acknowledged) <= logged
        with store.engine.connect() as conn:
            assert conn.exec_driver_sql("PRAGMA integrity_check").scalar() == "ok"

        session = api.get(f"/api/sessions/{sid}").json()
        assert session["next_slot"] == {"goal_index": 1, "repetition": 0}  # the interrupted slot runs again
        again = store.create_trial(sid, Slot(**session["next_slot"]), Pose(x=0, y=0))
        assert store.finish_trial(again.id, "collision").outcome == Outcome.collision
        assert api.get(f"/api/sessions/{sid}").json()["trials_done"] == 2
        api.close()
        store.close()
    finally:
        second.stop()
