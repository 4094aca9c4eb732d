"""The service routes the dashboard relies on beyond the core API: its static files and the Plotly bundle from
the installed wheel, world geometry, per-trial trajectory CSV and the read-only training-run endpoints."""

from __future__ import annotations

import csv
import io
import json
from contextlib import ExitStack

import pytest
from fastapi.testclient import TestClient
from helpers import TOKEN

from agent.metrics import EpisodeRecord, MetricsLog
from evaluation.app import app_factory
from evaluation.schemas import Plan, Point, Pose, Sample, SessionCreate, Slot
from evaluation.settings import RUNS_ENV, Settings
from evaluation.store import Store
from web.routes import plotly_bundle

LOCAL, REMOTE = ("127.0.0.1", 40000), ("192.0.2.7", 40000)


@pytest.fixture
def client():
    """Makes test clients of the app, each running the app's lifespan (its start-up) until the test ends."""
    with ExitStack() as apps:
        def make(store: Store, tmp_path, address=LOCAL) -> TestClient:
            app = app_factory(Settings(data_dir=tmp_path, token=TOKEN), store=store)
            return apps.enter_context(TestClient(app, client=address))

        yield make


def write_run(folder, episodes: int = 5, algo: str = "ddqn") -> None:
    folder.mkdir(parents=True)
    (folder / "config.json").write_text(json.dumps({"algo": algo, "world": "stage2", "seed": 3, "episodes": 50}))
    log = MetricsLog(folder / "episodes.csv")
    for e in range(episodes):
        log.write(EpisodeRecord(e, 10.0 * e, "success" if e % 2 else "timeout", 20 + e, 0.5, 0.1, 100 * e, 1.0 * e))
    log.close()


def test_dashboard_and_the_wheels_plotly_bundle_are_served(store, tmp_path, client):
    c = client(store, tmp_path)
    index = c.get("/")
    assert index.status_code == 200 and '<script type="module" src="js/main.js"></script>' in index.text
    assert c.get("/js/main.js").headers["content-type"].startswith("text/javascript")
    bundle = c.get("/vendor/plotly.min.js")
    assert bundle.status_code == 200 and bundle.headers["content-type"].startswith("text/javascript")
    assert bundle.content == plotly_bundle().read_bytes()
    assert c.get("/api/health").status_code == 200, "the static mount must not shadow the API"


def test_world_geometry_is_served_by_name_only(store, tmp_path, client):
    c = client(store, tmp_path)
    assert {"stage1", "stage2", "stage3", "stage4"} <= set(c.get("/api/worlds").json())
    world = c.get("/api/worlds/stage2").json()
    assert len(world["cylinders"]) == 4 and len(world["walls"]) == 4 and "source" not in world
    assert world["evaluation_goals"] and world["markers"]["items"]
    assert c.get("/api/worlds/stage9").status_code == 404
    assert c.get("/api/worlds/..%2Fsim%2Fworlds%2Fstage1").status_code in (404, 422)
    assert client(store, tmp_path, REMOTE).get("/api/worlds/stage1").status_code == 401


def test_trajectory_csv_holds_every_stored_pose(store, tmp_path, client):
    session = store.create_session(SessionCreate(name="s", world="stage1", algorithm="dqn"),
                                   Plan(goals=[Point(x=1.0, y=0.0)], trials_per_goal=1))
    trial = store.create_trial(session.id, Slot(goal_index=0, repetition=0), Pose(x=0.0, y=0.0))
    samples = [Sample(1e9 + i / 3, 0.1 * i, -0.05 * i, 0.01 * i, "odom" if i % 2 else "tracker") for i in range(7)]
    store.append_samples(trial.id, samples)
    c = client(store, tmp_path)
    r = c.get(f"/api/trials/{trial.id}/trajectory.csv")
    assert r.status_code == 200 and r.headers["content-type"].startswith("text/csv")
    assert f'filename="trial-{trial.id}-trajectory.csv"' in r.headers["content-disposition"]
    rows = list(csv.DictReader(io.StringIO(r.text)))
    assert [(float(w["t"]), float(w["x"]), float(w["y"]), float(w["yaw"]), w["source"]) for w in rows] == \
        [tuple(s) for s in samples]
    assert c.get("/api/trials/999/trajectory.csv").status_code == 404


def test_training_runs_are_listed_and_read_inside_the_runs_folder_only(store, tmp_path, monkeypatch, client):
    runs = tmp_path / "runs"
    write_run(runs / "stage2" / "ddqn-seed3", episodes=5)
    write_run(runs / "dqn-a", episodes=2, algo="dqn")
    write_run(tmp_path / "elsewhere", episodes=1)
    (runs / "link-out").symlink_to(tmp_path / "elsewhere")
    (runs / "broken").mkdir()
    (runs / "broken" / "episodes.csv").write_text("not,a,metrics,file\n")
    monkeypatch.setenv(RUNS_ENV, str(runs))
    c = client(store, tmp_path)

    listed = {r["name"]: r for r in c.get("/api/runs").json()}
    assert set(listed) == {"stage2/ddqn-seed3", "dqn-a", "broken"}, "a symlink out of the folder is not a run here"
    run = listed["stage2/ddqn-seed3"]
    assert (run["algorithm"], run["world"], run["seed"], run["episodes_planned"], run["episodes_done"]) == \
        ("ddqn", "stage2", 3, 50, 5)
    assert listed["broken"]["algorithm"] is None

    data = c.get("/api/runs/stage2/ddqn-seed3/episodes").json()
    assert data["episode"] == [0, 1, 2, 3, 4] and data["reward"] == [0.0, 10.0, 20.0, 30.0, 40.0]
    assert data["outcome"] == ["timeout", "success", "timeout", "success", "timeout"] and data["steps"][4] == 24

    assert c.get("/api/runs/link-out/episodes").status_code == 404
    assert c.get("/api/runs/stage2/../../elsewhere/episodes").status_code == 404
    broken = c.get("/api/runs/broken/episodes")
    assert broken.status_code == 422 and "not a training metrics file" in broken.json()["detail"]
    assert client(store, tmp_path, REMOTE).get("/api/runs").status_code == 401


def test_no_runs_folder_means_no_runs(store, tmp_path, monkeypatch, client):
    monkeypatch.setenv(RUNS_ENV, str(tmp_path / "missing"))
    assert client(store, tmp_path).get("/api/runs").json() == []
