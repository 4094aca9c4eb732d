"""The typed HTTP client (evaluation/client.py) against the app, and the service's settings (evaluation/settings.py):
which environment variables they read, and that init arguments win."""

from __future__ import annotations

import time
from pathlib import Path

import httpx
import pytest
from fastapi.testclient import TestClient
from helpers import TOKEN, free_port
from pydantic import ValidationError

from evaluation.app import app_factory
from evaluation.client import ApiError, EvaluationClient
from evaluation.schemas import AbortRequest, OperatorAction, OutcomeOverride, Pose, Sample, SessionCreate, Slot
from evaluation.settings import Settings


@pytest.fixture
def api(store, tmp_path):
    app = app_factory(Settings(data_dir=tmp_path, token=TOKEN, static_dir=None), store=store)
    with TestClient(app, client=("127.0.0.1", 40000)) as http:
        yield EvaluationClient(http=http, token=TOKEN)


def test_the_client_speaks_the_schemas(api, store):
    assert api.health().runner is False and "stage2" in api.worlds()
    session = api.create_session(SessionCreate(name="client", world="stage2", algorithm="DQN", trials_per_goal=1))
    assert (session.algorithm, session.trials_planned, session.next_slot) == ("dqn", 4, Slot(goal_index=0, repetition=0))
    assert api.session(session.id) == session and [s.id for s in api.sessions(algorithm="dqn")] == [session.id]
    with pytest.raises(ApiError) as refused:
        api.start_trial(session.id)
    assert refused.value.status_code == 409 and "no trial runner is attached" in str(refused.value)
    assert "HTTP 409" in str(refused.value)  # what arena.pipeline's callers look for
    assert api.confirm_start(session.id, OperatorAction(operator="ana")).kind == "robot_at_start"

    trial = store.create_trial(session.id, Slot(goal_index=0, repetition=0), Pose(x=0, y=0))
    store.append_samples(trial.id, [Sample(1000.0 + i, 0.1 * i, 0.0, 0.0) for i in range(3)])
    assert [t.state for t in api.session_trials(session.id)] == ["running"]
    assert [s.x for s in api.trajectory(trial.id, source="tracker")] == [0.0, 0.1, 0.2]
    assert api.trajectory(trial.id, source="odom") == []
    with pytest.raises(ApiError, match="HTTP 409"):  # no runner to abort it
        api.abort_trial(trial.id, AbortRequest(reason="test"))
    store.finish_trial(trial.id, "collision")
    changed = api.override_outcome(trial.id, OutcomeOverride(outcome="success", reason="the marker, not a wall"))
    assert (changed.outcome, changed.auto_outcome) == ("success", "collision") and api.trial(trial.id) == changed
    assert [t.id for t in api.trials(session_id=session.id, state="finished")] == [trial.id]
    assert "outcome_overridden" in {e.kind for e in api.trial_events(trial.id)}
    assert api.stats(session_id=session.id)["rows"][0]["trials"] == 1
    assert api.events(session_id=session.id, limit=1)[0].kind == "session_created"
    with pytest.raises(ApiError) as no_runner:
        api.live_state()
    assert no_runner.value.status_code == 503


def test_filters_are_checked_before_sending(api):
    with pytest.raises(ValidationError, match="unknown query parameter"):
        api.trials(algoritm="dqn")
    with pytest.raises(ValidationError):
        api.trials(limit=0)
    with pytest.raises(ApiError) as unknown:  # the untyped calls go out as they are: the service refuses
        api.get("/api/trials", {"algoritm": "dqn"})
    assert unknown.value.status_code == 422 and unknown.value.detail.startswith("unknown query parameter(s) 'algoritm'")


def test_writes_without_the_token_are_refused(api):
    api.token = ""
    with pytest.raises(ApiError) as refused:
        api.create_session(SessionCreate(name="x", world="stage2", algorithm="dqn"))
    assert refused.value.status_code == 401


def test_a_service_that_is_not_there_is_retried_then_reported():
    port = free_port()
    with EvaluationClient(f"http://127.0.0.1:{port}", retries=2, timeout=2) as api:
        started = time.monotonic()
        with pytest.raises(httpx.ConnectError):
            api.health()
        assert time.monotonic() - started >= 0.5, "two retries back off 0 s, then 0.5 s"
        with pytest.raises(TimeoutError, match="did not answer within"):
            api.wait_up(timeout=0.2, period=0.05)


def test_settings_read_their_two_environment_variables_only(monkeypatch, tmp_path):
    monkeypatch.setenv("ARENA_DATA_DIR", str(tmp_path / "d"))
    monkeypatch.setenv("ARENA_RUNS_DIR", "~/training")
    for name in ("ARENA_DB_URL", "ARENA_TOKEN", "ARENA_TOKEN_FILE", "ARENA_STATIC_DIR", "ARENA_WORLDS_DIR",
                 "DATA_DIR", "TOKEN", "DB_URL"):
        monkeypatch.setenv(name, "/from/the/environment")
    s = Settings()
    assert s.data_dir == tmp_path / "d" and s.runs_dir == Path("~/training").expanduser()
    assert (s.db_url, s.token, s.token_file, s.worlds_dir) == (None, None, None, None)
    assert s.database_url == f"sqlite:///{tmp_path / 'd' / 'arena.db'}" and s.token_path == tmp_path / "d" / "token"
    given = Settings(data_dir=tmp_path, runs_dir=tmp_path / "r", token="t" * 20)
    assert (given.data_dir, given.runs_dir) == (tmp_path, tmp_path / "r"), "init arguments win"
    assert "t" * 20 not in repr(given), "the token stays out of logs"
    with pytest.raises(ValidationError):
        Settings(colour="red")


def test_settings_defaults(monkeypatch):
    monkeypatch.delenv("ARENA_DATA_DIR", raising=False)
    monkeypatch.delenv("ARENA_RUNS_DIR", raising=False)
    s = Settings()
    assert (s.data_dir, s.runs_dir, s.database_url) == (Path("data"), Path("runs"), "sqlite:///data/arena.db")
    assert s.static_dir is not None and (s.static_dir / "index.html").is_file()
