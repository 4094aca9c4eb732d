"""The eight shipped models: present, small, self-describing, fit for their task, and still driving as well as
their benchmark says, under the realistic sensor and actuation models and the default start jitter.

Each check is a small budget of `arena evaluate`'s protocol with a fixed seed (so the run is deterministic);
the floors sit a few trials under what that budget measured, so a changed simulator, observation or weight
file fails the test. BENCHMARKS.md ("Shipped models") has the full-budget figures."""

from __future__ import annotations

import pytest
import torch

from agent.config import GENERATED
from agent.evaluate import run_trials, summarise
from agent.model_file import MODELS_DIR, check_model, load_model, reduction_of, shipped_models
from domain.task import task_config
from domain.world import load_world
from sim.procgen import held_out_paths

torch.set_num_threads(1)

STAGE_MODELS = [f"{algo}_stage{k}" for k in (1, 2, 3) for algo in ("dqn", "ddqn")]
GENERAL_MODELS = ["dqn_general", "ddqn_general"]
TRIALS = 5  # per goal

# successes out of 4 goals x TRIALS on the model's own world (stage models), measured with this budget
STAGE_FLOORS = {"dqn_stage1": 19, "ddqn_stage1": 17, "dqn_stage2": 18, "ddqn_stage2": 19,  # measured 20 18 19 20
                "dqn_stage3": 19, "ddqn_stage3": 16}  # measured 20 17
# successes out of 4 goals x 2 trials on each of the 20 held-out worlds + stage1-4 (general models), measured
GENERAL_FLOORS = {"dqn_general": 156, "ddqn_general": 162}  # of 192; measured 159 and 165


def test_all_eight_are_shipped():
    assert set(STAGE_MODELS + GENERAL_MODELS) <= set(shipped_models())


@pytest.mark.parametrize("name", STAGE_MODELS + GENERAL_MODELS)
def test_metadata_records_how_it_was_made_and_fits_its_task(name):
    assert (MODELS_DIR / f"{name}.pt").stat().st_size < 1_000_000
    model = load_model(name)
    algo, world = name.split("_")
    meta = model.metadata
    if world == "general":
        assert (meta["algorithm"], meta["world"], meta["sensors"]) == (algo, GENERATED, "realistic")
        assert meta["training"]["command"].startswith(f"arena train --algo {algo} --episodes ")
        assert "--preset general" in meta["training"]["command"] and reduction_of(model) == "sector_min"
    else:
        assert (meta["algorithm"], meta["world"]) == (algo, world) and reduction_of(model) == "beam"
        assert meta["training"]["command"].startswith(f"arena train --algo {algo} --world {world} ")
    assert meta["training"]["seed"] == 1 and meta["arena_version"]
    check_model(model, task_config(meta["task"]), None)
    assert all(p.dtype == torch.float32 for p in model.network.parameters())


@pytest.mark.parametrize("name", STAGE_MODELS)
def test_stage_models_on_their_own_world(name):
    world = load_world(name.split("_")[1])
    row = summarise(run_trials(load_model(name), world, task_config("paper"), trials=TRIALS, seed=0), 0.2)
    assert row["successes"] >= STAGE_FLOORS[name], row


@pytest.mark.parametrize("name", GENERAL_MODELS)
def test_general_models_on_the_held_out_set(name):
    model = load_model(name)
    worlds = [load_world(p) for p in held_out_paths()] + [load_world(f"stage{k}") for k in (1, 2, 3, 4)]
    successes = sum(summarise(run_trials(model, w, task_config("paper"), trials=2, seed=0), 0.2)["successes"]
                    for w in worlds)
    assert successes >= GENERAL_FLOORS[name], f"{successes} of {len(worlds) * 8}"
