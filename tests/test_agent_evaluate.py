"""The evaluation protocol and `arena evaluate`, with hand-built policies whose outcome is known."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
import yaml

from agent.evaluate import run_trials, summarise
from agent.model_file import action_spec, load_model, observation_spec, save_model
from agent.networks import PAPER_NETWORK, build_q_network
from arena.cli import main
from domain.task import TaskConfig
from domain.world import load_world

torch.set_num_threads(1)

ROW_FIELDS = {"trials", "successes", "success_rate", "collisions", "timeouts", "episode_time_mean",
              "episode_time_std", "path_length_mean"}


@pytest.fixture
def straight_model(tmp_path):
    """A policy that always drives straight ahead (action 2, angular 0)."""
    net = build_q_network(PAPER_NETWORK)
    with torch.no_grad():
        net[-1].weight.zero_()
        net[-1].bias.copy_(torch.tensor([0.0, 0.0, 1.0, 0.0, 0.0]))
    meta = {"algorithm": "dqn", "world": "stage1", "observation": observation_spec(),
            "actions": action_spec(TaskConfig.paper()), "network": PAPER_NETWORK.to_dict(), "task": "paper",
            "training": {"command": "hand-built", "seed": 0}, "arena_version": "0.1.0"}
    save_model(tmp_path / "straight.pt", net, meta)
    return tmp_path / "straight.pt"


@pytest.fixture
def corridor(tmp_path):
    """A user's world file: a 3 x 1 m room, spawn at its west end facing east, one goal 1 m ahead."""
    walls = [{"center": [0.0, 0.575], "size": [3.3, 0.15]}, {"center": [0.0, -0.575], "size": [3.3, 0.15]},
             {"center": [1.575, 0.0], "size": [0.15, 1.3]}, {"center": [-1.575, 0.0], "size": [0.15, 1.3]}]
    world = {"name": "corridor", "bounds": {"xmin": -1.5, "xmax": 1.5, "ymin": -0.5, "ymax": 0.5},
             "spawn": {"x": -1.0, "y": 0.0, "yaw": 0.0}, "walls": walls,
             "training_goals": {"xmin": -1.2, "xmax": 1.2, "ymin": -0.2, "ymax": 0.2},
             "evaluation_goals": [[0.0, 0.0]]}
    path = tmp_path / "corridor.yaml"
    path.write_text(yaml.safe_dump(world))
    return path


def test_driving_straight_from_the_stage1_spawn_collides_on_every_goal(straight_model):
    world = load_world("stage1")
    trials = run_trials(load_model(straight_model), world, TaskConfig.paper(), trials=3)
    assert len(trials) == 12 and [t.goal_index for t in trials] == [0] * 3 + [1] * 3 + [2] * 3 + [3] * 3
    assert all(t.outcome == "collision" for t in trials)
    for t in trials:  # stopped at the east wall (inner face x = 1.85) once closer than 0.12 m (+- noise)
        assert 0.12 - 0.04 < 1.85 - t.path[-1, 0] < 0.12 + 0.01
        assert t.steps == len(t.path) - 1
    row = summarise(trials, 0.2)
    assert row["collisions"] == 12 and row["successes"] == 0 and row["success_rate"] == 0.0
    assert row["episode_time_mean"] is None and row["path_length_mean"] is None


def test_evaluate_cli_on_a_user_world_writes_the_row(straight_model, corridor, tmp_path, capsys):
    out_json = tmp_path / "row.json"
    code = main(["evaluate", "--model", str(straight_model), "--world", str(corridor), "--trials", "4",
                 "--jitter", "0.05", "3", "--json", str(out_json), "--out", str(tmp_path / "eval")])
    assert code == 0
    printed = capsys.readouterr().out
    assert "100.0%" in printed and "goal (0, 0)" in printed
    assert "realistic LDS-01 and actuation; start jitter +-0.05 m, +-3 deg" in printed
    row = json.loads(out_json.read_text())
    assert ROW_FIELDS <= set(row)
    assert row["trials"] == 4 and row["successes"] == 4 and row["success_rate"] == 1.0
    assert row["collisions"] == 0 and row["timeouts"] == 0
    # 1 m to go, arrival inside 0.25 m: about 0.75 m at 0.15 m/s = 5 s (25 steps of 0.2 s)
    assert row["path_length_mean"] == pytest.approx(0.76, abs=0.06)
    assert row["episode_time_mean"] == pytest.approx(5.1, abs=0.4) and row["episode_time_std"] < 0.4
    assert len(row["goals"]) == 1 and row["goals"][0]["goal"] == [0.0, 0.0] and ROW_FIELDS <= set(row["goals"][0])
    assert json.loads((tmp_path / "eval" / "evaluation.json").read_text()) == row
    assert (tmp_path / "eval" / "trajectories.png").stat().st_size > 10_000


def test_default_starts_are_spread_out(straight_model):
    """+-0.25 m and +-30 deg by default, so the trials of one goal are distinct runs."""
    trials = run_trials(load_model(straight_model), load_world("stage2"), TaskConfig.paper(), trials=40)
    starts = np.array([t.path[0] for t in trials])
    assert np.ptp(starts[:, 0]) > 0.4 and np.ptp(starts[:, 1]) > 0.4 and np.abs(starts).max() <= 0.25
    assert len({t.steps for t in trials}) > 10


def test_evaluate_over_several_worlds_reports_each_and_all(straight_model, corridor, tmp_path, capsys):
    out_json = tmp_path / "rows.json"
    code = main(["evaluate", "--model", str(straight_model), "--worlds", f"stage1,{corridor}", "--trials", "2",
                 "--jitter", "0.05", "3", "--json", str(out_json), "--out", str(tmp_path / "eval")])
    assert code == 0
    printed = capsys.readouterr().out
    assert "DQN over 2 worlds (10 trials" in printed
    row = json.loads(out_json.read_text())
    assert [w["world"] for w in row["worlds"]] == ["stage1", "corridor"]
    assert row["trials"] == 10 and row["successes"] == 2 and row["collisions"] == 8  # corridor: 2 of 2; stage1: 0 of 8
    assert (tmp_path / "eval" / "trajectories_corridor.png").exists()


def test_epsilon_changes_behaviour_and_is_reproducible(straight_model):
    world = load_world("stage1")
    model = load_model(straight_model)
    a = run_trials(model, world, TaskConfig.paper(), trials=2, epsilon=0.5, seed=1)
    b = run_trials(model, world, TaskConfig.paper(), trials=2, epsilon=0.5, seed=1)
    assert [t.steps for t in a] == [t.steps for t in b]
    straight = run_trials(model, world, TaskConfig.paper(), trials=2, epsilon=0.0, seed=1)
    assert [t.steps for t in a] != [t.steps for t in straight]


def test_bad_arguments_are_one_clear_line(straight_model, capsys):
    assert main(["evaluate", "--model", "no_such_model", "--world", "stage1"]) == 2
    assert "no such model file" in capsys.readouterr().err
    assert main(["evaluate", "--model", str(straight_model), "--world", "stage1", "--trials", "0"]) == 2
    assert "--trials must be >= 1" in capsys.readouterr().err
