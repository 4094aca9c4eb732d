"""Training configurations: the algorithm stored once, declared validation, and run files of every age."""

from __future__ import annotations

import json

import pytest
import torch
from pydantic import ValidationError

import agent.learner
from agent.config import TrainConfig, preset_config
from agent.networks import NetworkSpec
from agent.train import load_run_config, train
from arena.cli import main

torch.set_num_threads(1)


def _double_flags(monkeypatch, config: TrainConfig, out) -> set[bool]:
    """Which ``double`` the learner's TD targets were computed with during a tiny run of ``config``."""
    seen = set()
    real = agent.learner.next_state_value

    def spy(online, target, next_obs, double):
        seen.add(double)
        return real(online, target, next_obs, double)

    monkeypatch.setattr(agent.learner, "next_state_value", spy)
    train(config, out, progress_bar=False)
    return seen


@pytest.mark.parametrize("algo, double", [("dqn", False), ("ddqn", True)])
def test_the_algorithm_alone_decides_dqn_or_ddqn(monkeypatch, tmp_path, algo, double):
    """``TrainConfig(algo="dqn")`` once trained a DDQN (the learner kept its own ``algo="ddqn"``)."""
    config = TrainConfig(algo=algo, world="stage1", episodes=2, n_envs=2, network=NetworkSpec(hidden=(16,)),
                         learning_starts=16, batch_size=16, replay_size=1000)
    assert config.double is double
    assert _double_flags(monkeypatch, config, tmp_path) == {double}
    written = json.loads((tmp_path / "config.json").read_text())
    assert written["algo"] == algo and "algo" not in written["learner"]


def test_bad_values_are_refused_and_the_cli_says_so_in_one_line(tmp_path, capsys):
    with pytest.raises(ValidationError, match="episodes"):
        TrainConfig(episodes=0)
    with pytest.raises(ValidationError, match="algo"):
        TrainConfig(algo="dqnn")
    with pytest.raises(ValidationError, match="must not exceed start"):
        TrainConfig(epsilon={"start": 0.1, "end": 0.5})
    with pytest.raises(ValidationError, match="Extra inputs"):
        TrainConfig(learner={"algo": "dqn", "lr": 1e-3, "bogus": 1}, algo="dqn")
    with pytest.raises(ValidationError, match="frozen"):
        TrainConfig().episodes = 5
    assert main(["train", "--algo", "dqn", "--world", "stage1", "--episodes", "-3", "--out", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err.strip()
    assert err == "arena train: error: TrainConfig: episodes: Input should be greater than or equal to 1 (got -3)"


def test_run_files_written_before_the_algorithm_was_stored_once_still_load(tmp_path):
    old = preset_config("fast", algo="dqn", world="stage1").to_dict()
    old["learner"]["algo"] = "dqn"  # as every config.json written before
    (tmp_path / "config.json").write_text(json.dumps(old))
    config = load_run_config(tmp_path)
    assert config.algo == "dqn" and not config.double and config == preset_config("fast", algo="dqn", world="stage1")
    assert TrainConfig.from_dict(json.loads(config.to_json())) == config
    old["learner"]["algo"] = "ddqn"  # a file that contradicts itself is refused, naming the file
    (tmp_path / "config.json").write_text(json.dumps(old))
    with pytest.raises(ValueError, match=r"config\.json: TrainConfig: algo 'dqn' and learner\.algo 'ddqn' disagree"):
        load_run_config(tmp_path)


def test_replace_validates():
    config = preset_config("paper", algo="ddqn", world="stage2")
    assert config.replace(episodes=10).episodes == 10 and config.episodes == 5000
    with pytest.raises(ValidationError, match="n_envs"):
        config.replace(n_envs=0)
