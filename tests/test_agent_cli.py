"""`arena train`, `arena plot` and their errors, through the real entry point."""

from __future__ import annotations

import pytest
import torch

from agent.metrics import read_metrics
from agent.model_file import load_model
from arena.cli import build_parser, main

torch.set_num_threads(1)


@pytest.fixture
def trained(tmp_path):
    out = tmp_path / "dqn_a"
    assert main(["train", "--algo", "dqn", "--world", "stage1", "--episodes", "8", "--seed", "2", "--out", str(out),
                 "--no-progress"]) == 0
    return out


def test_train_writes_a_complete_run_and_records_its_command(trained):
    for name in ("config.json", "episodes.csv", "checkpoint.pt", "replay.npz", "model.pt", "training_curve.png"):
        assert (trained / name).exists(), name
    assert len(read_metrics(trained / "episodes.csv")) == 8
    meta = load_model(trained).metadata
    assert meta["training"]["command"] == (f"arena train --algo dqn --world stage1 --episodes 8 --seed 2 "
                                           f"--preset fast --out {trained}")
    assert meta["algorithm"] == "dqn" and meta["training"]["preset"] == "fast"


def test_resume_continues_and_refuses_a_different_run(trained, capsys):
    assert main(["train", "--resume", "--episodes", "11", "--out", str(trained), "--no-progress"]) == 0
    assert [r.episode for r in read_metrics(trained / "episodes.csv")] == list(range(11))
    assert main(["train", "--resume", "--algo", "ddqn", "--out", str(trained)]) == 2
    assert "does not match the run" in capsys.readouterr().err
    assert main(["train", "--algo", "dqn", "--world", "stage1", "--out", str(trained)]) == 2
    assert "already holds a training run" in capsys.readouterr().err


def test_plot_overlays_runs(trained, tmp_path):
    other = tmp_path / "ddqn_b"
    assert main(["train", "--algo", "ddqn", "--world", "stage1", "--episodes", "5", "--out", str(other),
                 "--no-progress"]) == 0
    png = tmp_path / "fig4.png"
    assert main(["plot", str(trained), str(other), "--out", str(png)]) == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 20_000


def test_parser_contract_and_input_errors(tmp_path, capsys):
    args = build_parser().parse_args(["agent", "run", "--model", "ddqn_stage2", "--namespace", "tb3_1", "--pose", "odom",
                                      "--connect", "tcp/127.0.0.1:7447"])
    assert (args.model, args.namespace, args.pose, args.connect) == ("ddqn_stage2", "tb3_1", "odom", ["tcp/127.0.0.1:7447"])
    args = build_parser().parse_args(["agent", "run", "--model", "dqn_general", "--model", "ddqn_general"])
    assert (args.model, args.models) == ("dqn_general", ["dqn_general", "ddqn_general"])  # several: the first drives
    args = build_parser().parse_args(["train", "--algo", "ddqn", "--world", "stage2", "--out", "runs/x"])
    assert (args.episodes, args.seed, args.preset, args.resume) == (None, 1, "fast", False)
    assert main(["train", "--world", "stage1", "--out", str(tmp_path / "x")]) == 2
    assert "--algo and --world are required" in capsys.readouterr().err
    assert main(["train", "--resume", "--out", str(tmp_path / "nothing")]) == 2
    assert main(["plot", str(tmp_path / "nothing")]) == 2
