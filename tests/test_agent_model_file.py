"""Model files: round trip, size, and refusing a model that does not fit the task."""

from __future__ import annotations

import logging

import pytest
import torch

from agent.model_file import ModelError, action_spec, check_model, load_model, observation_spec, save_model
from agent.networks import PAPER_NETWORK, NetworkSpec, build_q_network
from domain.task import TaskConfig

torch.set_num_threads(1)


def _metadata(spec: NetworkSpec = PAPER_NETWORK, world: str = "stage1", **over) -> dict:
    meta = {"algorithm": "ddqn", "world": world, "observation": observation_spec(),
            "actions": action_spec(TaskConfig.paper()), "network": spec.to_dict(), "task": "paper",
            "training": {"command": "arena train ...", "seed": 1}, "arena_version": "0.1.0"}
    meta.update(over)
    return meta


def test_round_trip_keeps_weights_and_metadata_in_a_small_float32_file(tmp_path):
    net = build_q_network(PAPER_NETWORK).double()  # saved as float32 whatever it was trained in
    save_model(tmp_path / "m.pt", net, _metadata())
    assert (tmp_path / "m.pt").stat().st_size < 1_000_000
    model = load_model(tmp_path / "m.pt")
    assert model.algorithm == "ddqn" and model.world == "stage1" and model.spec == PAPER_NETWORK
    assert all(p.dtype == torch.float32 for p in model.network.parameters())
    x = torch.randn(3, 26)
    assert torch.allclose(model.network(x), net.float()(x))
    assert not model.network.training
    check_model(model, TaskConfig.paper(), "stage1")


def test_a_run_directory_resolves_to_its_model(tmp_path):
    save_model(tmp_path / "model.pt", build_q_network(PAPER_NETWORK), _metadata())
    assert load_model(tmp_path).source == str(tmp_path / "model.pt")


def test_observation_mismatch_is_refused(tmp_path):
    obs = {**observation_spec(), "beams": list(range(0, 360, 30)), "size": 14}
    save_model(tmp_path / "m.pt", build_q_network(PAPER_NETWORK), _metadata(observation=obs))
    with pytest.raises(ModelError, match="observation size is 14"):
        check_model(load_model(tmp_path / "m.pt"), TaskConfig.paper())


def test_action_set_mismatch_is_refused(tmp_path):
    save_model(tmp_path / "m.pt", build_q_network(PAPER_NETWORK), _metadata())
    other = TaskConfig(actions=(-1.0, -0.5, 0.0, 0.5, 1.0))
    with pytest.raises(ModelError, match="action angular_z"):
        check_model(load_model(tmp_path / "m.pt"), other)
    with pytest.raises(ModelError, match="action linear_x"):
        check_model(load_model(tmp_path / "m.pt"), TaskConfig(linear_speed=0.2))


def test_network_shape_mismatch_is_refused(tmp_path):
    small = NetworkSpec(hidden=(64,))
    save_model(tmp_path / "m.pt", build_q_network(small), _metadata(spec=PAPER_NETWORK))
    with pytest.raises(ModelError, match="weights do not match"):
        load_model(tmp_path / "m.pt")
    three_actions = NetworkSpec(n_actions=3)
    save_model(tmp_path / "n.pt", build_q_network(three_actions), _metadata(spec=three_actions))
    with pytest.raises(ModelError, match="26 inputs to 3 actions"):
        check_model(load_model(tmp_path / "n.pt"), TaskConfig.paper())


def test_another_world_is_allowed_with_a_warning(tmp_path, caplog):
    save_model(tmp_path / "m.pt", build_q_network(PAPER_NETWORK), _metadata(world="stage1"))
    with caplog.at_level(logging.WARNING):
        check_model(load_model(tmp_path / "m.pt"), TaskConfig.paper(), "stage3")
    assert "trained on world 'stage1'" in caplog.text and "'stage3'" in caplog.text


def test_unreadable_or_foreign_files_are_refused(tmp_path):
    (tmp_path / "junk.pt").write_bytes(b"not a model at all")
    with pytest.raises(ModelError, match="not a readable model file"):
        load_model(tmp_path / "junk.pt")
    torch.save({"weights": {}}, tmp_path / "foreign.pt")
    with pytest.raises(ModelError, match="not an arena model file"):
        load_model(tmp_path / "foreign.pt")
    with pytest.raises(ModelError, match="no such model file"):
        load_model(tmp_path / "missing.pt")
    with pytest.raises(ModelError, match="no such model file"):
        load_model("ddqn_stage9")
