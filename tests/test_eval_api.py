"""The evaluation service's HTTP API: auth, validation, runner plug-in, statistics and exports."""

from __future__ import annotations

import csv
import io
import os
import stat
from contextlib import ExitStack

import pytest
from fastapi.testclient import TestClient
from helpers import TOKEN

from domain.world import load_world
from evaluation.app import app_factory
from evaluation.auth import TokenFileError
from evaluation.runner_protocol import RunnerError
from evaluation.schemas import Pose, Sample, SessionOut, Slot, TrialOut
from evaluation.settings import Settings
from evaluation.store import Store

AUTH = {"Authorization": f"Bearer {TOKEN}"}
LOCAL = ("127.0.0.1", 40000)


class StoreRunner:
    """A runner that does no driving: it records trials in the store the way the real runner does."""

    def __init__(self, store: Store) -> None:
        self.store, self.calls, self.refuse = store, [], None

    def start_trial(self, session: SessionOut, slot: Slot, operator: str) -> TrialOut:
        if self.refuse:
            raise RunnerError(self.refuse)
        self.calls.append(("start", session.id, slot, operator))
        return self.store.create_trial(session.id, slot, Pose(x=0.0, y=0.0), actor=operator)

    def abort_trial(self, trial: TrialOut, operator: str, reason: str) -> None:
        self.calls.append(("abort", trial.id, operator, reason))
        self.store.finish_trial(trial.id, "aborted", actor="runner", reason=reason)

    def confirm_at_start(self, session: SessionOut, operator: str) -> None:
        self.calls.append(("confirm", session.id, operator))

    def close(self) -> None:
        self.calls.append(("close",))


def app(store: Store, tmp_path, runner=None, **settings):
    if not settings:
        settings = Settings(data_dir=tmp_path, token=TOKEN, static_dir=None)
    else:
        settings = Settings(data_dir=tmp_path, **settings)
    return app_factory(settings, runner=runner, store=store)


@pytest.fixture
def client():
    """Makes test clients of the app, each running the app's lifespan (its start-up) until the test ends."""
    with ExitStack() as apps:
        def make(store: Store, tmp_path, runner=None, address=LOCAL, **settings) -> TestClient:
            return apps.enter_context(TestClient(app(store, tmp_path, runner, **settings), client=address))

        yield make


def create_session(c: TestClient, **fields) -> dict:
    r = c.post("/api/sessions", json={"name": "campaign", "world": "stage2", "algorithm": "DQN",
                                      "robot_namespace": "tb3_1", **fields}, headers=AUTH)
    assert r.status_code == 201, r.text
    return r.json()


def test_token_is_generated_once_owner_only_and_reused(tmp_path, store, capsys, client):
    client(store, tmp_path, static_dir=None)
    path = tmp_path / "token"
    token = path.read_text().strip()
    assert stat.S_IMODE(os.stat(path).st_mode) == 0o600
    assert token in capsys.readouterr().err
    c = client(store, tmp_path, static_dir=None)
    assert capsys.readouterr().err == ""  # printed once only
    assert c.post("/api/sessions/1/confirm-start", json={}, headers={"Authorization": f"Bearer {token}"}).status_code == 404
    path.chmod(0o644)
    with pytest.raises(TokenFileError, match="chmod 600"):
        client(store, tmp_path, static_dir=None)


def test_writes_need_the_token_and_reads_are_open_to_loopback_only(tmp_path, store, client):
    local, remote = client(store, tmp_path), client(store, tmp_path, address=("192.168.1.20", 40000))
    body = {"name": "a", "world": "stage2", "algorithm": "dqn"}
    for headers in ({}, {"Authorization": "Bearer wrong-token-000000000000"}, {"Authorization": "Basic eDp5"}):
        r = local.post("/api/sessions", json=body, headers=headers)
        assert r.status_code == 401 and "API token" in r.json()["detail"]
        assert r.headers["www-authenticate"] == "Bearer"
    assert local.post("/api/sessions", json=body, headers=AUTH).status_code == 201
    assert local.get("/api/sessions").status_code == 200
    assert remote.get("/api/sessions").status_code == 401
    assert remote.get("/api/sessions", headers=AUTH).status_code == 200


def test_a_session_defaults_to_the_worlds_four_goals_four_times(tmp_path, store, client):
    session = create_session(client(store, tmp_path))
    goals = [[g["x"], g["y"]] for g in session["plan"]["goals"]]
    assert goals == load_world("stage2").evaluation_goals
    assert session["plan"]["trials_per_goal"] == 4 and session["trials_planned"] == 16
    assert session["algorithm"] == "dqn" and session["next_slot"] == {"goal_index": 0, "repetition": 0}


@pytest.mark.parametrize("fields,status,message", [
    ({"world": "stage9"}, 422, "unknown world 'stage9'; available: stage1"),
    ({"goals": [{"x": 5.0, "y": 0.0}]}, 422, "goal 0 (5.0, 0.0) is outside world 'stage2'"),
    ({"robot_namespace": "tb3-1"}, 422, "invalid robot namespace"),
    ({"name": "a\u0000b"}, 422, "NUL"),
    ({"trials_per_goal": 0}, 422, "greater than or equal to 1"),
    ({"algorithm": "dqn ddqn"}, 422, "should match pattern"),
    ({"colour": "red"}, 422, "Extra inputs are not permitted"),
])
def test_bad_session_input_is_a_422_saying_what_is_wrong(tmp_path, store, fields, status, message, client):
    body = {"name": "a", "world": "stage2", "algorithm": "dqn", **fields}
    r = client(store, tmp_path).post("/api/sessions", json=body, headers=AUTH)
    assert r.status_code == status and message in r.text


def test_non_finite_goals_and_unknown_ids_are_refused(tmp_path, store, client):
    c = client(store, tmp_path)
    r = c.post("/api/sessions", content='{"name": "a", "world": "stage2", "algorithm": "dqn", "goals": [{"x": NaN, "y": 0}]}',
               headers={**AUTH, "Content-Type": "application/json"})
    assert r.status_code == 422 and "finite number" in r.text
    assert c.get("/api/trials/7").json() == {"detail": "trial 7 not found"}
    assert c.get("/api/sessions/99999999999").status_code == 422


def test_unknown_query_parameters_are_refused_not_ignored(tmp_path, store, client):
    c = client(store, tmp_path)
    r = c.get("/api/trials", params={"algoritm": "dqn"})
    assert r.status_code == 422 and "unknown query parameter(s) 'algoritm'; expected: algorithm," in r.json()["detail"]
    assert c.get("/api/trials", params={"algorithm": "dqn"}).status_code == 200
    r = c.get("/api/health", params={"verbose": "1"})  # a route without query parameters
    assert r.status_code == 422 and r.json()["detail"] == "unknown query parameter(s) 'verbose'; expected: none"
    assert c.post("/api/sessions?dry_run=1", json={}, headers=AUTH).status_code == 422


def test_the_plan_answers_how_many_trials_as_the_cli_does(tmp_path, store, client):
    c = client(store, tmp_path)
    r = c.get("/api/stats/plan", params={"p1": 1.0, "p2": 0.5})
    assert r.status_code == 200, r.text
    answer = r.json()
    assert answer["trials_per_algorithm"] == 12 and answer["paper_trials"] == 4
    assert answer["paper_power"] == pytest.approx(1 / 16)  # 4/4 vs 0/4 is the only rejected outcome
    for bad in ({"p1": 1.5, "p2": 0.5}, {"p1": 0.9}, {"p1": 0.9, "p2": 0.5, "power": 1.0}):
        assert c.get("/api/stats/plan", params=bad).status_code == 422, bad


def test_the_openapi_schema_documents_json_errors_and_no_null_query_values(tmp_path, store, client):
    spec = client(store, tmp_path).get("/openapi.json").json()
    csv_401 = spec["paths"]["/api/export/trials.csv"]["get"]["responses"]["401"]["content"]
    assert list(csv_401) == ["application/json"]
    (session_id,) = [p for p in spec["paths"]["/api/trials"]["get"]["parameters"] if p["name"] == "session_id"]
    assert session_id["schema"]["type"] == "integer" and "anyOf" not in session_id["schema"]


def test_start_and_abort_without_a_runner_are_409(tmp_path, store, client):
    c = client(store, tmp_path)
    session = create_session(c)
    r = c.post(f"/api/sessions/{session['id']}/trials", headers=AUTH)
    assert r.status_code == 409 and "no trial runner is attached" in r.json()["detail"]
    trial = store.create_trial(session["id"], Slot(goal_index=0, repetition=0), Pose(x=0, y=0))
    assert c.post(f"/api/trials/{trial.id}/abort", json={}, headers=AUTH).status_code == 409
    assert c.get("/api/health").json()["running_trials"] == [trial.id]
    for live in ("/api/live/state", "/api/live/stream"):  # mounted, saying why there is nothing
        r = c.get(live)
        assert r.status_code == 503 and "no trial runner is attached" in r.json()["detail"]


def test_the_runner_plugs_in_for_start_abort_and_confirm(tmp_path, store):
    runner = StoreRunner(store)
    with TestClient(app(store, tmp_path, runner), client=LOCAL) as c:
        session = create_session(c)
        sid = session["id"]
        first = c.post(f"/api/sessions/{sid}/trials", json={"operator": "ana"}, headers=AUTH)
        assert first.status_code == 201 and first.json()["state"] == "running"
        assert runner.calls[0] == ("start", sid, Slot(goal_index=0, repetition=0), "ana")
        busy = c.post(f"/api/sessions/{sid}/trials", headers=AUTH)
        assert busy.status_code == 409 and "still running on robot 'tb3_1'" in busy.json()["detail"]
        aborted = c.post(f"/api/trials/{first.json()['id']}/abort", json={"operator": "ana", "reason": "too close"},
                         headers=AUTH)
        assert aborted.status_code == 202 and aborted.json()["outcome"] == "aborted"
        picked = c.post(f"/api/sessions/{sid}/trials", json={"goal_index": 2, "repetition": 3}, headers=AUTH)
        assert picked.json()["goal_index"] == 2 and picked.json()["repetition"] == 3
        assert c.post(f"/api/sessions/{sid}/trials", json={"goal_index": 4, "repetition": 0}, headers=AUTH).status_code == 422
        store.finish_trial(picked.json()["id"], "success")
        runner.refuse = "the tracker does not see the robot"
        refused = c.post(f"/api/sessions/{sid}/trials", headers=AUTH)
        assert refused.status_code == 409 and refused.json()["detail"] == "the tracker does not see the robot"
        event = c.post(f"/api/sessions/{sid}/confirm-start", json={"operator": "bo", "note": "re-placed"}, headers=AUTH)
        assert event.status_code == 201 and event.json()["kind"] == "robot_at_start"
        no_hub = c.get("/api/live/state")
        assert no_hub.status_code == 503 and "no live data" in no_hub.json()["detail"]  # a runner without a hub
        kinds = [(e["kind"], e["actor"]) for e in c.get(f"/api/sessions/{sid}/events").json()]
        assert ("abort_requested", "ana") in kinds and ("robot_at_start", "bo") in kinds
    assert runner.calls[-1] == ("close",)  # the app closes its runner on shutdown


def test_override_via_the_api_keeps_the_automatic_decision(tmp_path, store, client):
    c = client(store, tmp_path)
    session = create_session(c)
    trial = store.create_trial(session["id"], Slot(goal_index=0, repetition=0), Pose(x=0, y=0))
    body = {"outcome": "success", "reason": "the wall contact was the goal marker", "operator": "ana"}
    assert c.post(f"/api/trials/{trial.id}/outcome", json=body, headers=AUTH).status_code == 409  # still running
    store.finish_trial(trial.id, "collision")
    assert c.post(f"/api/trials/{trial.id}/outcome", json={**body, "reason": ""}, headers=AUTH).status_code == 422
    changed = c.post(f"/api/trials/{trial.id}/outcome", json=body, headers=AUTH).json()
    assert (changed["outcome"], changed["auto_outcome"], changed["override_reason"]) == ("success", "collision", body["reason"])
    assert [t["id"] for t in c.get("/api/trials", params={"outcome": "success", "algorithm": "DQN"}).json()] == [trial.id]
    assert c.get("/api/trials", params={"outcome": "collision"}).json() == []


def finished_trials(store: Store, session_id: int, outcomes: list[str]) -> list[TrialOut]:
    done = []
    for i, outcome in enumerate(outcomes):
        t = store.create_trial(session_id, Slot(goal_index=i % 4, repetition=i // 4), Pose(x=0, y=0))
        store.append_samples(t.id, [Sample(1000.0 + k, 0.5 * k, 0.0, 0.0) for k in range(5)])
        done.append(store.finish_trial(t.id, outcome, episode_time=20.0 + i))
    return done


def test_statistics_in_every_format(tmp_path, store, client):
    c = client(store, tmp_path)
    dqn, ddqn = create_session(c), create_session(c, algorithm="ddqn", robot_namespace="tb3_2")
    finished_trials(store, dqn["id"], ["success", "success", "collision", "timeout"])
    finished_trials(store, ddqn["id"], ["success"] * 4)
    result = c.get("/api/stats").json()
    assert [(r["algorithm"], r["trials"], r["successes"]) for r in result["rows"]] == [("ddqn", 4, 4), ("dqn", 4, 2)]
    cmp = result["comparisons"][0]
    assert [cmp[k] for k in ("a", "a_successes", "a_failures", "b", "b_successes", "b_failures")] == ["dqn", 2, 2, "ddqn", 4, 0]
    assert any("ddof=1" in d for d in result["definitions"])
    assert [r["algorithm"] for r in c.get("/api/stats", params={"algorithm": "dqn"}).json()["rows"]] == ["dqn"]
    table = c.get("/api/stats/table.csv")
    assert table.headers["content-type"].startswith("text/csv") and len(table.text.splitlines()) == 3
    assert "<table" in c.get("/api/stats/table.html").text
    assert r"\toprule" in c.get("/api/stats/table.tex").text


def test_exports_as_csv_and_json(tmp_path, store, client):
    c = client(store, tmp_path)
    session = create_session(c, model_id="ddqn-stage2-ep900", model_hash="sha256:ab12")
    trials = finished_trials(store, session["id"], ["success", "collision"])
    rows = list(csv.DictReader(io.StringIO(c.get("/api/export/trials.csv").text)))
    assert [r["trial_id"] for r in rows] == [str(t.id) for t in trials]
    assert rows[0]["model_hash"] == "sha256:ab12" and rows[1]["outcome"] == "collision" and rows[0]["path_length"] == "2.0"
    dump = c.get("/api/export/trials.json", params={"session_id": session["id"]}).json()
    assert len(dump["sessions"]) == 1 and len(dump["trials"]) == 2
    assert {e["kind"] for e in dump["events"]} == {"session_created", "trial_started", "trial_finished"}
    one = c.get(f"/api/trials/{trials[0].id}/export.json").json()
    assert len(one["samples"]) == 5 and one["session"]["id"] == session["id"]


def test_dashboard_is_served_at_the_root_when_present(tmp_path, store, client):
    static = tmp_path / "static"
    static.mkdir()
    (static / "index.html").write_text("<h1>arena dashboard</h1>")
    c = client(store, tmp_path, token=TOKEN, static_dir=static)
    assert "arena dashboard" in c.get("/").text
    assert c.get("/api/health").json()["status"] == "ok"
    assert "swagger" in client(store, tmp_path).get("/").text.lower()  # without a dashboard: the API docs


TWO_MODELS = [{"model_id": "dqn_general", "algorithm": "DQN", "model_hash": "sha256:aa"},
              {"model_id": "ddqn_general", "algorithm": "ddqn"}]


def test_a_session_of_two_models_is_counterbalanced_and_splits_table_one_by_model(tmp_path, store, client):
    c = client(store, tmp_path)
    session = create_session(c, algorithm=None, models=TWO_MODELS)
    plan = session["plan"]
    assert (session["algorithm"], session["model_id"], session["model_hash"]) == \
        ("dqn+ddqn", "dqn_general + ddqn_general", "")
    assert plan["order"] == "abba" and plan["order_seed"] is None
    assert plan["assignment"] == [[0, 1, 1, 0], [1, 0, 0, 1], [0, 1, 1, 0], [1, 0, 0, 1]]
    assert [m["algorithm"] for m in plan["models"]] == ["dqn", "ddqn"]  # lower-cased as a session's
    assert c.get(f"/api/sessions/{session['id']}").json()["plan"] == plan  # stored as created
    trials = finished_trials(store, session["id"], ["success"] * 6 + ["collision", "timeout"])
    # each trial records the model its slot was assigned, hash included where the session named one
    for t in trials:
        m = plan["models"][plan["assignment"][t.goal_index][t.repetition]]
        assert (t.model_id, t.algorithm, t.model_hash) == (m["model_id"], m["algorithm"], m["model_hash"])
    rows = c.get("/api/stats", params={"session_id": session["id"]}).json()["rows"]
    assert [(r["algorithm"], r["models"], r["trials"]) for r in rows] == [("ddqn", ["ddqn_general"], 4),
                                                                          ("dqn", ["dqn_general"], 4)]
    assert sum(r["successes"] for r in rows) == 6
    stats = c.get("/api/stats").json()
    assert [c["a"] for c in stats["comparisons"]] == ["dqn"]  # Fisher's test within the one session
    table = list(csv.DictReader(io.StringIO(c.get("/api/stats/table.csv").text)))
    assert [(r["algorithm"], r["models"]) for r in table] == [("ddqn", "ddqn_general"), ("dqn", "dqn_general")]
    only_dqn = c.get("/api/trials", params={"algorithm": "dqn"}).json()
    assert len(only_dqn) == 4 and {t["model_id"] for t in only_dqn} == {"dqn_general"}
    rows = list(csv.DictReader(io.StringIO(c.get("/api/export/trials.csv", params={"algorithm": "ddqn"}).text)))
    assert {(r["model_id"], r["session_name"]) for r in rows} == {("ddqn_general", "campaign")} and len(rows) == 4
    dump = c.get("/api/export/trials.json", params={"algorithm": "dqn"}).json()
    assert [s["id"] for s in dump["sessions"]] == [session["id"]] and len(dump["trials"]) == 4


def test_a_random_order_is_stored_with_its_seed_and_reproduced(tmp_path, store, client):
    c = client(store, tmp_path)
    one = create_session(c, algorithm=None, models=TWO_MODELS, order="random", order_seed=11, trials_per_goal=6)
    two = create_session(c, algorithm=None, models=TWO_MODELS, order="random", order_seed=11, trials_per_goal=6)
    assert one["plan"]["assignment"] == two["plan"]["assignment"]
    assert all(row.count(0) == row.count(1) == 3 for row in one["plan"]["assignment"])
    drawn = create_session(c, algorithm=None, models=TWO_MODELS, order="random")
    assert isinstance(drawn["plan"]["order_seed"], int)  # drawn, and kept so the order can be reproduced


@pytest.mark.parametrize("fields,message", [
    ({"models": TWO_MODELS}, "for one model, or models for several; not both"),
    ({"algorithm": None, "models": TWO_MODELS[:1]}, "at least 2 items"),
    ({"algorithm": None, "models": [TWO_MODELS[0], {**TWO_MODELS[1], "model_id": "dqn_general"}]},
     "own model_id: dqn_general named twice"),
    ({"algorithm": None, "models": [TWO_MODELS[0], {**TWO_MODELS[1], "algorithm": "dqn"}]},
     "own algorithm: dqn named twice"),
    ({"algorithm": None, "models": TWO_MODELS, "trials_per_goal": 3}, "must be a multiple of the number of models"),
    ({"algorithm": None, "models": TWO_MODELS, "order": "latin"}, "Input should be 'abba' or 'random'"),
    ({"algorithm": None, "models": TWO_MODELS, "order_seed": 3}, "order_seed is the seed of order 'random'"),
    ({"algorithm": None, "models": TWO_MODELS, "order": "random", "order_seed": -1}, "greater than or equal to 0"),
    ({"order": "abba"}, "apply to a session of several models"),
    ({"algorithm": None}, "give the session's algorithm"),
    ({"algorithm": None, "models": [{"model_id": "", "algorithm": "dqn"}, TWO_MODELS[1]]}, "at least 1 character"),
    ({"algorithm": None, "models": [{"model_id": "a", "algorithm": "x" * 20}, {"model_id": "b", "algorithm": "y" * 20}]},
     "must fit 32 characters"),
])
def test_bad_model_lists_and_orders_are_a_422_saying_what_is_wrong(tmp_path, store, fields, message, client):
    body = {"name": "a", "world": "stage2", "algorithm": "dqn", **fields}
    r = client(store, tmp_path).post("/api/sessions", json=body, headers=AUTH)
    assert r.status_code == 422 and message in r.text, r.text
    assert store.list_sessions() == []


def test_a_drive_back_is_asked_of_runners_that_drive_robots_back(tmp_path, store, client):
    class ReturningRunner(StoreRunner):
        def request_return(self, session: SessionOut) -> None:
            if self.refuse:
                raise RunnerError(self.refuse)
            self.calls.append(("return", session.id))

    runner = ReturningRunner(store)
    c = client(store, tmp_path, runner)
    sid = create_session(c)["id"]
    assert c.post(f"/api/sessions/{sid}/return", json={}).status_code == 401
    event = c.post(f"/api/sessions/{sid}/return", json={"operator": "ana"}, headers=AUTH)
    assert event.status_code == 202 and event.json()["kind"] == "return_requested" and runner.calls == [("return", sid)]
    runner.refuse = "robot 'tb3_1' is running trial 3"
    refused = c.post(f"/api/sessions/{sid}/return", json={}, headers=AUTH)
    assert refused.status_code == 409 and refused.json()["detail"] == runner.refuse
    assert c.post("/api/sessions/999/return", json={}, headers=AUTH).status_code == 404
    plain = client(store, tmp_path, StoreRunner(store))
    refused = plain.post(f"/api/sessions/{sid}/return", json={}, headers=AUTH)
    assert refused.status_code == 409 and "does not drive robots back" in refused.json()["detail"]
