"""Training that learns: a short fast-preset run on stage1 ends far above a random policy, and the general
preset's loop runs in generated arenas under the realistic models."""

from __future__ import annotations

import torch

from agent.config import GENERATED, preset_config
from agent.evaluate import run_trials, summarise
from agent.metrics import read_metrics
from agent.model_file import load_model
from agent.run_files import MODEL
from agent.train import train
from domain.task import TaskConfig
from domain.world import load_world

torch.set_num_threads(1)
TRIALS = 10  # per goal


def test_a_short_stage1_run_beats_a_random_policy_by_far(tmp_path):
    world = load_world("stage1")
    config = preset_config("fast", algo="ddqn", world="stage1", episodes=700, seed=2)
    train(config, tmp_path, progress_bar=False)
    model = load_model(tmp_path / MODEL)

    def success(epsilon: float) -> float:  # the same trials, realistic models and jitter; epsilon 1 = random
        trials = run_trials(model, world, TaskConfig.paper(), trials=TRIALS, epsilon=epsilon, seed=1)
        return summarise(trials, 0.2)["success_rate"]

    trained, random = success(0.0), success(1.0)
    assert random <= 0.1, random  # measured: 0.025
    assert trained >= 0.9, f"trained {trained:.0%} vs random {random:.0%}"  # measured: 1.00 (40 trials)


def test_the_general_preset_trains_in_generated_arenas_with_realistic_sensors(tmp_path):
    config = preset_config("general", algo="dqn", world=GENERATED, episodes=60, seed=4)
    assert (config.sensors, config.randomise, config.world) == ("realistic", True, GENERATED)
    train(config, tmp_path, progress_bar=False)
    records = read_metrics(tmp_path / "episodes.csv")
    assert len(records) == 60 and {r.outcome for r in records} <= {"success", "collision", "timeout"}
    meta = load_model(tmp_path / MODEL).metadata
    assert meta["world"] == GENERATED and meta["sensors"] == "realistic"
