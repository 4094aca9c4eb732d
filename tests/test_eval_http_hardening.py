"""The evaluation service's HTTP edge under attack (issue 15): every finding of an attacker's trial of
`arena serve`, each against a real uvicorn on a free port with the service's own server configuration
(:func:`evaluation.connection_guard.server_config`), driven by httpx and raw sockets; the open-file starvation
and the Host check against a real `arena serve` process; Swagger UI and the dashboard under the CSP in
headless Chromium."""

from __future__ import annotations

import csv
import io
import os
import socket
import stat
import threading
import time
from collections.abc import Iterator
from contextlib import closing, contextmanager
from pathlib import Path

import httpx
import pytest
import uvicorn
from helpers import PYTHON, TOKEN, free_port, wait_until
from web_stack import Process, needs_chromium

from agent.metrics import COLUMNS
from evaluation.app import app_factory
from evaluation.connection_guard import server_config
from evaluation.db import create_engine
from evaluation.http_guard import host_names
from evaluation.schemas import Pose, Slot
from evaluation.settings import Settings
from evaluation.store import Store

AUTH = {"Authorization": f"Bearer {TOKEN}"}
SESSION = {"name": "s", "world": "stage1", "algorithm": "dqn"}


@contextmanager
def served(tmp_path: Path, **settings) -> Iterator[str]:
    """The service's app under uvicorn as `arena serve` configures it, in a thread; yields its base URL."""
    port = free_port()
    fields = {"data_dir": tmp_path / "data", "token": TOKEN, "runs_dir": tmp_path / "runs",
              "allowed_hosts": host_names("127.0.0.1"), **settings}
    config = Settings(**fields)
    server = uvicorn.Server(server_config(app_factory(config), config, "127.0.0.1", port, log_level="warning"))
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    try:
        wait_until(lambda: server.started, 30, "uvicorn to start")
        yield f"http://127.0.0.1:{port}"
    finally:
        server.should_exit = True
        thread.join(timeout=15)


@pytest.fixture
def service(tmp_path) -> Iterator[str]:
    with served(tmp_path, header_timeout_s=1.0, body_timeout_s=1.0, max_body_bytes=64 * 1024) as url:
        yield url


def raw_socket(url: str) -> socket.socket:
    host, port = url.removeprefix("http://").split(":")
    return socket.create_connection((host, int(port)), timeout=10)


def closed_by_server(s: socket.socket, within: float) -> bool:
    """Whether the server closes ``s`` within ``within`` s (reading past any response it sends first)."""
    s.settimeout(within)
    try:
        while s.recv(65536):
            pass
    except TimeoutError:
        return False
    except ConnectionResetError:
        pass
    return True


# Bodies: lone surrogates, short echoes, a size limit before authentication


@pytest.mark.parametrize("path, body", [
    ("/api/sessions", b'{"name": "\\ud800", "world": "stage1", "algorithm": "dqn"}'),
    ("/api/sessions", b'{"name": "s", "world": "stage1", "algorithm": "dqn", "\\udfff": 1}'),
    ("/api/sessions", b'{"name": "s", "world": "\\ud800", "algorithm": "dqn"}'),
    ("/api/trials/1/outcome", b'{"outcome": "success", "reason": "\\ud800", "operator": "x"}'),
    ("/api/trials/1/abort", b'{"reason": "\\udc00"}'),
])
def test_a_lone_surrogate_in_a_post_body_gets_a_json_4xx_not_a_500(service, path, body):
    r = httpx.post(service + path, content=body, headers={**AUTH, "Content-Type": "application/json"})
    assert 400 <= r.status_code < 500, r.text
    assert r.json()["detail"]


def test_a_422_echoes_only_a_short_prefix_of_the_input(service):
    big = "A" * 20_000
    r = httpx.post(service + "/api/sessions", json={**SESSION, "name": big, "notes": big}, headers=AUTH)
    assert r.status_code == 422
    assert len(r.content) < 2_000, f"a 422 of {len(r.content)} bytes echoes the body back"
    assert any(str(e.get("input", "")).startswith("AAAA") for e in r.json()["detail"])


def test_a_body_over_the_limit_gets_413_before_the_token_is_checked(service):
    big = b"x" * (256 * 1024)
    by_length = httpx.post(service + "/api/sessions", content=big)  # no token: a 401 would mean it was read
    assert by_length.status_code == 413 and "bytes" in by_length.json()["detail"]

    def chunks():  # no Content-Length: counted while it streams
        for _ in range(16):
            yield b"x" * (16 * 1024)

    streamed = httpx.post(service + "/api/sessions", content=chunks(), headers=AUTH)
    assert streamed.status_code == 413 and "bytes" in streamed.json()["detail"]
    assert httpx.post(service + "/api/sessions", json=SESSION, headers=AUTH).status_code == 201


def test_a_body_that_trickles_in_gets_408(service):
    with closing(raw_socket(service)) as s:
        s.sendall(b"POST /api/sessions HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: application/json\r\n"
                  b"Content-Length: 100\r\n\r\n{")
        s.settimeout(10)
        assert s.recv(65536).startswith(b"HTTP/1.1 408 ")


# Connections: idle and slow sockets are closed, and never starve a new client


def test_a_connection_that_never_sends_a_request_is_closed(service):
    with closing(raw_socket(service)) as s:
        assert closed_by_server(s, within=5.0)


def test_a_request_head_sent_a_byte_at_a_time_is_cut_off(service):
    with closing(raw_socket(service)) as s:
        s.sendall(b"GET /api/health HTTP/1.1\r\n")
        deadline = time.monotonic() + 6
        closed = False
        while time.monotonic() < deadline and not closed:
            try:
                s.sendall(b"X")  # a header that never ends, one byte every 0.2 s
            except (BrokenPipeError, ConnectionResetError):
                closed = True
                break
            closed = closed_by_server(s, within=0.2)
        assert closed, "a slowloris head kept its connection for 6 s"


def test_a_kept_alive_connection_that_then_trickles_is_closed(service):
    with closing(raw_socket(service)) as s:
        s.sendall(b"GET /api/health HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n")
        s.settimeout(5)
        assert s.recv(65536).startswith(b"HTTP/1.1 200 ")
        s.sendall(b"G")  # uvicorn cancels its keep-alive timer on any byte
        assert closed_by_server(s, within=5.0)


def test_idle_sockets_past_the_connection_limit_close_the_oldest_and_health_still_answers(tmp_path):
    with served(tmp_path, max_connections=8) as url:
        idle = [raw_socket(url) for _ in range(40)]
        try:
            started = time.monotonic()
            assert httpx.get(url + "/api/health", timeout=5).status_code == 200
            assert time.monotonic() - started < 2
            assert closed_by_server(idle[0], within=5.0), "the oldest idle socket was kept"
        finally:
            for s in idle:
                s.close()


def test_a_thousand_idle_sockets_cannot_use_up_the_open_files_of_arena_serve(tmp_path):
    """The attack at a small scale: `arena serve` with an open-file limit of 512 and 700 idle sockets."""
    port = free_port()
    argv = [PYTHON, "-m", "arena.cli", "serve", "--no-runner", "--port", str(port), "--data-dir", str(tmp_path)]
    process = Process(["bash", "-c", 'ulimit -n 512 && exec "$@"', "serve", *argv])
    url = f"http://127.0.0.1:{port}"
    idle: list[socket.socket] = []
    try:
        wait_until(lambda: _answers(url), 60, "arena serve to start", detail=process.output)
        for _ in range(700):
            try:
                idle.append(raw_socket(url))
            except OSError:
                break
        time.sleep(0.5)
        answers = [_answers(url, timeout=3) for _ in range(5)]
        assert all(answers), f"/api/health starved by {len(idle)} idle sockets:\n{process.output()[-2000:]}"
        assert "Too many open files" not in process.output()
    finally:
        for s in idle:
            s.close()
        process.stop()


def _answers(url: str, timeout: float = 1.0) -> bool:
    try:
        return httpx.get(url + "/api/health", timeout=timeout).status_code == 200
    except httpx.HTTPError:
        return False


# Host allow-list: DNS rebinding


def test_a_request_naming_a_foreign_host_is_refused(service):
    port = service.rsplit(":", 1)[1]
    assert httpx.get(service + "/api/sessions", headers={"Host": f"attacker.example:{port}"}).status_code == 400
    for host in (f"127.0.0.1:{port}", f"localhost:{port}", "localhost", f"[::1]:{port}"):
        assert httpx.get(service + "/api/sessions", headers={"Host": host}).status_code == 200, host


def test_arena_serve_on_every_interface_answers_its_names_and_ip_literals_only(tmp_path):
    port = free_port("0.0.0.0")
    process = Process([PYTHON, "-m", "arena.cli", "serve", "--no-runner", "--host", "0.0.0.0", "--port", str(port),
                       "--data-dir", str(tmp_path), "--allowed-host", "lab.example", "--allowed-host", "*.lab.test"])
    url = f"http://127.0.0.1:{port}"
    try:
        wait_until(lambda: _answers(url), 60, "arena serve to start", detail=process.output)
        for host in ("lab.example", "pc7.lab.test", socket.gethostname(), "localhost", "10.1.2.3", "127.0.0.1"):
            assert httpx.get(url + "/api/health", headers={"Host": f"{host}:{port}"}).status_code == 200, host
        assert httpx.get(url + "/api/health", headers={"Host": "rebind.attacker.example"}).status_code == 400
    finally:
        process.stop()


# Exports: formula injection


def test_csv_exports_write_formula_text_inert_and_the_model_hash_refuses_one(tmp_path, service):
    assert httpx.post(service + "/api/sessions", json={**SESSION, "model_hash": "=1+1"}, headers=AUTH).status_code == 422
    session = {**SESSION, "name": "=HYPERLINK(\"http://x\")", "operator": "@SUM(A1)", "model_id": "-2+3",
               "model_hash": "sha256:ab="}
    created = httpx.post(service + "/api/sessions", json=session, headers=AUTH)
    assert created.status_code == 201, created.text
    store = Store.open(f"sqlite:///{tmp_path / 'data' / 'arena.db'}")  # beside the service's, as the runner writes
    try:
        trial = store.create_trial(created.json()["id"], Slot(goal_index=0, repetition=0), Pose(x=-1.5, y=0))
        store.finish_trial(trial.id, "success")
        store.override_outcome(trial.id, "collision", "\tcmd|' /C calc'!A0", "+op")
    finally:
        store.close()
    rows = list(csv.DictReader(io.StringIO(httpx.get(service + "/api/export/trials.csv").text)))
    assert rows[0]["session_name"] == "'=HYPERLINK(\"http://x\")"
    assert rows[0]["operator"] == "'@SUM(A1)" and rows[0]["model_id"] == "'-2+3"
    assert rows[0]["override_reason"].startswith("'\t") and rows[0]["model_hash"] == "sha256:ab="
    assert rows[0]["start_x"] == "-1.5", "numbers stay numbers"


def test_the_table_csv_writes_formula_text_inert():
    from evaluation.stats import Stats, StatsRow
    from evaluation.table_export import to_csv

    row = StatsRow(world="+stage", algorithm="-dqn", trials=0, successes=0, success_rate=None, success_ci95=None,
                   episode_time_mean=None, episode_time_std=None, spl=None, path_length_mean=-1.5, collisions=0,
                   timeouts=0, excluded=0)
    out = next(csv.DictReader(io.StringIO(to_csv(Stats(rows=[row], comparisons=[])))))
    assert out["world"] == "'+stage" and out["algorithm"] == "'-dqn" and out["path_length_mean"] == "-1.5"


# Training runs: NaN and broken CSV files


def _run_file(runs: Path, name: str, rows: list[list[str]]) -> None:
    (runs / name).mkdir(parents=True)
    with open(runs / name / "episodes.csv", "w", newline="") as f:
        csv.writer(f).writerows([COLUMNS, *rows])


def test_a_run_with_nan_reads_as_null_and_a_broken_one_gets_422(tmp_path, service):
    runs = tmp_path / "runs"
    _run_file(runs, "nan", [["0", "nan", "timeout", "5", "nan", "", "5", "0.1"], ["1", "2.5", "success", "5", "0.5",
                                                                                    "0.1", "10", "0.2"]])
    _run_file(runs, "huge", [["0", "1.0", "x" * (128 * 1024 + 1), "5", "0.5", "0.1", "5", "0.1"]])
    nan = httpx.get(service + "/api/runs/nan/episodes")
    assert nan.status_code == 200, nan.text
    assert nan.json()["reward"] == [None, 2.5] and nan.json()["epsilon"] == [None, 0.5]
    huge = httpx.get(service + "/api/runs/huge/episodes")
    assert huge.status_code == 422 and len(huge.content) < 1000, huge.text[:300]
    assert httpx.get(service + "/api/runs").status_code == 200


# Headers, the docs page, the database file


def test_every_response_carries_the_security_headers(service):
    port = service.rsplit(":", 1)[1]
    answers = [httpx.get(service + "/api/health"), httpx.get(service + "/api/sessions/999"), httpx.get(service + "/"),
               httpx.post(service + "/api/sessions", content=b"x" * 100_000),
               httpx.get(service + "/api/health", headers={"Host": f"evil.example:{port}"}), httpx.get(service + "/docs")]
    assert [r.status_code for r in answers] == [200, 404, 200, 413, 400, 200]
    for r in answers:
        assert "frame-ancestors 'none'" in r.headers["content-security-policy"], r.url
        assert r.headers["x-content-type-options"] == "nosniff"


def test_the_docs_page_loads_swagger_ui_from_this_service(service):
    page = httpx.get(service + "/docs")
    assert page.status_code == 200 and "://" not in page.text, "the docs page names another host"
    for asset in ("swagger-ui-bundle.js", "swagger-ui.css"):
        assert f'"/docs/assets/{asset}"' in page.text
        assert httpx.get(f"{service}/docs/assets/{asset}").status_code == 200
    assert "'sha256-" in page.headers["content-security-policy"]


def test_the_sqlite_file_is_owner_only_also_when_it_was_created_world_readable(tmp_path):
    data = tmp_path / "data"
    data.mkdir(mode=0o755)
    old = data / "arena.db"
    old.touch(mode=0o644)
    os.chmod(old, 0o644)
    old.with_name("arena.db-wal").touch()
    os.chmod(old.with_name("arena.db-wal"), 0o644)
    create_engine(f"sqlite:///{old}").dispose()
    assert stat.S_IMODE(old.stat().st_mode) == 0o600
    assert stat.S_IMODE(old.with_name("arena.db-wal").stat().st_mode) == 0o600
    fresh = tmp_path / "other" / "arena.db"
    previous = os.umask(0o022)
    try:
        engine = create_engine(f"sqlite:///{fresh}")
        with engine.connect():
            pass
        engine.dispose()
    finally:
        os.umask(previous)
    assert stat.S_IMODE(fresh.stat().st_mode) == 0o600


# In a browser: the CSP breaks neither the dashboard nor Swagger UI

VIOLATIONS = """window.cspViolations = [];
document.addEventListener("securitypolicyviolation",
                          (e) => window.cspViolations.push(`${e.violatedDirective} ${e.blockedURI}`));"""


@needs_chromium
def test_the_dashboard_and_swagger_ui_run_under_the_csp(tmp_path, page):
    runs = tmp_path / "runs"
    _run_file(runs, "r1", [[str(e), str(e * 1.5), "success", "5", "0.5", "0.1", "5", "0.1"] for e in range(30)])
    with served(tmp_path) as url:
        page.add_init_script(VIOLATIONS)
        page.goto(url + "/docs")
        page.get_by_text("/api/health").first.wait_for()
        assert page.evaluate("window.cspViolations") == []
        page.goto(url + "/")
        page.locator("#training-runs input").first.wait_for()
        page.wait_for_function("() => (document.getElementById('training-chart').data || []).length > 0")
        assert page.evaluate("window.cspViolations") == []
