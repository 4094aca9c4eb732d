"""``arena select``: snapshots of a run scored on worlds apart from the test set, the best one copied."""

from __future__ import annotations

import pytest
import torch

from agent.config import GENERATED, preset_config
from agent.model_file import load_model
from agent.networks import NetworkSpec
from agent.select import select, snapshots
from agent.train import train
from arena.cli import main

torch.set_num_threads(1)


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("general")
    config = preset_config("general", algo="ddqn", world=GENERATED, episodes=40, seed=5)
    config = config.replace(snapshot_every=20, n_envs=8, network=NetworkSpec(hidden=(32, 32)), learning_starts=64)
    train(config, out, progress_bar=False)
    return out


def test_snapshots_are_kept_every_n_episodes(run):
    assert [e for e, _ in snapshots(run)] == [20, 40]
    assert [e for e, _ in snapshots(run, from_episode=30)] == [40]
    assert load_model(snapshots(run)[0][1]).metadata["training"]["episodes"] == 20


def test_the_best_snapshot_wins_and_is_copied(run, tmp_path, capsys):
    best, scored = select(run, ["stage1"], trials=1, processes=1)
    top = max(s[2]["successes"] for s in scored)
    assert best in [p for _, p, r in scored if r["successes"] == top]
    out = tmp_path / "chosen.pt"
    assert main(["select", str(run), "--worlds", "stage1", "--trials", "1", "--processes", "1", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "<- best" in printed
    copied, original = load_model(out), load_model(best)
    assert all(torch.equal(a, b) for a, b in zip(copied.network.state_dict().values(),
                                                  original.network.state_dict().values(), strict=True))
    selected = copied.metadata["selected"]
    assert selected["snapshot"] == best.name and selected["by"].startswith(f"arena select {run} --worlds stage1")
    assert selected["validation_success_rate"] == round(top / scored[0][2]["trials"], 4)
    assert {k: v for k, v in copied.metadata.items() if k != "selected"} == original.metadata


def test_a_run_without_snapshots_is_one_clear_line(tmp_path, capsys):
    (tmp_path / "model.pt").write_bytes(b"")
    assert main(["select", str(tmp_path), "--worlds", "stage1"]) == 2
    assert "no snapshots" in capsys.readouterr().err
