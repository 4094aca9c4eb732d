"""The main job: ``arena demo`` runs the whole system on embedded defaults (virtual robot + camera ->
tracker -> live agent -> evaluation service, here with ``--foxglove`` too) and an unattended session, prints the
Table-I row, and leaves every trial with its trajectory in the database."""

from __future__ import annotations

import re
import sqlite3
import subprocess

from helpers import PYTHON, REPO, free_port, shipped_model


def test_demo_runs_an_unattended_session_end_to_end(zenoh_ports, tmp_path):
    shipped_model("ddqn_stage1")
    data = tmp_path / "demo"
    foxglove = free_port()
    out = subprocess.run([PYTHON, "-m", "arena.cli", "demo", "--world", "stage1", "--trials", "1", "--exit", "--quiet",
                          "--port", str(free_port()), "--data-dir", str(data), "--foxglove", str(foxglove)],
                         cwd=REPO, capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-3000:]
    row = re.search(r"stage1 DDQN\s+(\d+)/(\d+)", out.stdout)  # domain.stats.format_row: successes/trials
    assert row, out.stdout
    successes, trials = int(row[1]), int(row[2])
    assert trials == 4, "one trial per evaluation goal"
    assert successes >= 3, f"the shipped DDQN reached only {successes}/4 goals through the tracker"
    assert "dashboard: http://127.0.0.1:" in out.stdout
    assert f"Foxglove WebSocket connection to ws://127.0.0.1:{foxglove}" in out.stdout  # `arena foxglove` came up
    db = sqlite3.connect(data / "arena.db")
    outcomes = [r[0] for r in db.execute("select outcome from trials")]
    assert len(outcomes) == 4 and None not in outcomes
    per_trial = dict(db.execute("select trial_id, count(*) from trajectory_samples where source = 'tracker' group by trial_id"))
    assert len(per_trial) == 4 and min(per_trial.values()) > 20, "every trial keeps the tracker's trajectory"
