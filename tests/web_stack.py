"""The real stack the dashboard tests drive: `arena serve` (uvicorn, temp SQLite) on a free loopback port,
the virtual robot and a scripted agent over Zenoh, and Debian's headless Chromium through Playwright.

conftest.py registers this module as a plugin (pytest_plugins), so its fixtures (stack, browser, page) reach
every test without an import; the tests import only its plain names (NS, needs_chromium, screenshot, ...)."""

from __future__ import annotations

import os
import socket
import subprocess
import threading
import time
from collections import deque
from pathlib import Path

import httpx
import pytest
from helpers import PYTHON, REPO, free_port

from arena.processes import terminate

CHROMIUM = Path("/usr/bin/chromium")
CHROMIUM_ARGS = ["--headless=new", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                 "--disable-background-networking", "--disable-component-update", "--disable-sync"]
SCREENSHOTS = REPO / "artifacts" / "screenshots"
NS = "tb3_1"

needs_chromium = pytest.mark.skipif(not CHROMIUM.exists(), reason=f"browser tests need Debian's Chromium at {CHROMIUM} "
                                    "(apt-get install chromium)")


def lan_address() -> str | None:
    """This machine's own non-loopback IPv4 address (no packet is sent), or None where it has none: a page
    loaded through it reaches the service as a client from another machine would."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        try:
            s.connect(("192.0.2.1", 9))  # TEST-NET-1: only picks the outgoing interface
        except OSError:
            return None
        address = s.getsockname()[0]
    return None if address.startswith("127.") else address


class Process:
    """A child process whose output is collected by a thread, so a chatty child never blocks and a failing
    test can show what it said."""

    def __init__(self, argv: list[str], cwd: Path = REPO, env: dict | None = None) -> None:
        self.argv = argv
        self.proc = subprocess.Popen(argv, cwd=cwd, env={**os.environ, **(env or {})}, stdout=subprocess.PIPE,
                                     stderr=subprocess.STDOUT, text=True)
        self.lines: deque[str] = deque(maxlen=200)
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        for line in self.proc.stdout:
            self.lines.append(line.rstrip())

    def output(self) -> str:
        return "\n".join(self.lines)

    def wait_for_line(self, ending: str, timeout: float = 60.0) -> None:
        """Wait for a line ending in ``ending``; if none comes, stop the process and fail with its output."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if any(line.endswith(ending) for line in list(self.lines)):
                return
            if self.proc.poll() is not None:
                break
            time.sleep(0.05)
        self.stop()
        raise AssertionError(f"{' '.join(self.argv)} did not print '{ending}':\n{self.output()}")

    def stop(self) -> None:
        terminate(self.proc, grace=15)
        self._reader.join(timeout=5)


class Service:
    """`arena serve` on a free port of ``host`` (loopback by default) with a temp data dir (SQLite file and
    token in it)."""

    def __init__(self, data_dir: Path, *args: str, env: dict | None = None, host: str = "127.0.0.1") -> None:
        self.port = free_port(host)
        self.url = f"http://{host}:{self.port}"
        self.data_dir = data_dir
        self.process = Process([PYTHON, "-m", "arena.cli", "serve", "--host", host, "--port", str(self.port),
                                "--data-dir", str(data_dir), *args], env=env)
        try:
            self._wait_ready()
        except BaseException:
            self.process.stop()  # never leave a half-started service behind
            raise
        self.token = (data_dir / "token").read_text().strip()
        self.api = httpx.Client(base_url=self.url, headers={"Authorization": f"Bearer {self.token}"}, timeout=10)

    def _wait_ready(self, timeout: float = 60.0) -> None:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if self.process.proc.poll() is not None:
                break
            try:
                if httpx.get(f"{self.url}/api/health", timeout=1).status_code in (200, 401):  # 401: not loopback
                    return
            except httpx.HTTPError:
                pass
            time.sleep(0.2)
        raise AssertionError(f"arena serve did not come up on {self.url}:\n{self.process.output()}")

    def stop(self) -> None:
        self.api.close()
        self.process.stop()


def start_robot(*extra: str) -> Process:
    """`arena sim robot` in stage1 from sim/, as a lab would start it."""
    robot = Process([PYTHON, "-m", "arena.cli", "sim", "robot", "--world", "stage1", "--namespace", NS, *extra],
                    cwd=REPO / "sim")
    robot.wait_for_line("ready")
    return robot


def start_tracker(camera_info: Path) -> Process:
    """`arena tracker run` on the simulator's camera over Zenoh, following marker 0 as robot NS."""
    tracker = Process([PYTHON, "-m", "arena.cli", "tracker", "run", "--source", "zenoh", "--world", "stage1",
                       "--camera", str(camera_info), "--robot", f"0={NS}"])
    tracker.wait_for_line("ready")
    return tracker


def start_agent(*models: str) -> Process:
    """The scripted agent; holding ``models``, it answers model selections for them."""
    agent = Process([PYTHON, str(REPO / "tests" / "procs" / "web_agent.py"), NS, *models])
    agent.wait_for_line("ready")
    return agent


@pytest.fixture
def stack():
    """Starts processes on demand and stops every one of them, last first, whatever the test did."""
    started: list = []

    class Stack:
        def service(self, data_dir: Path, *args: str, env: dict | None = None, host: str = "127.0.0.1") -> Service:
            started.append(Service(data_dir, *args, env=env, host=host))
            return started[-1]

        def robot(self, *extra: str) -> Process:
            started.append(start_robot(*extra))
            return started[-1]

        def agent(self, *models: str) -> Process:
            started.append(start_agent(*models))
            return started[-1]

        def tracker(self, camera_info: Path) -> Process:
            started.append(start_tracker(camera_info))
            return started[-1]

    yield Stack()
    for thing in reversed(started):
        thing.stop()


@pytest.fixture(scope="module")
def browser():
    playwright_api = pytest.importorskip("playwright.sync_api")
    playwright_api.expect.set_options(timeout=15_000)  # generous: the test machine is shared and often busy
    with playwright_api.sync_playwright() as p:
        b = p.chromium.launch(executable_path=str(CHROMIUM), args=CHROMIUM_ARGS)
        yield b
        b.close()


@pytest.fixture
def page(browser):
    """A fresh page (own sessionStorage) that fails the test on any uncaught script error or alert."""
    context = browser.new_context(viewport={"width": 1366, "height": 900})
    pg = context.new_page()
    pg.set_default_timeout(30_000)
    pg.errors, pg.dialogs = [], []
    pg.on("pageerror", lambda exc: pg.errors.append(str(exc)))
    pg.on("dialog", lambda d: (pg.dialogs.append(d.message), d.dismiss()))
    yield pg
    context.close()
    assert not pg.errors, f"script errors on the page: {pg.errors}"
    assert not pg.dialogs, f"the page opened alert/confirm dialogs: {pg.dialogs}"


def screenshot(pg, selector: str, name: str) -> None:
    SCREENSHOTS.mkdir(parents=True, exist_ok=True)
    pg.locator(selector).screenshot(path=str(SCREENSHOTS / f"{name}.png"))
