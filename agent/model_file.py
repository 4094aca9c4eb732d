"""Model files: float32 Q-network weights plus the metadata needed to use them safely.

A model file (``torch.save`` of ``{"metadata": dict, "weights": state_dict}``, loaded with
``weights_only=True`` so it can never run code) records the algorithm, the world it was trained on, the
observation and action spec, the network shape, the task rules, the training command, seed and project
version. :func:`check_model` refuses a model whose observation, actions or network do not match the task it
is about to drive; a different world is allowed (evaluating transfer is legitimate) but warned about.
"""

from __future__ import annotations

import hashlib
import logging
from dataclasses import dataclass
from pathlib import Path

import torch
from torch import nn

from agent.networks import NetworkSpec, build_q_network
from domain.atomic_file import replace_atomically
from domain.scan import OBS_RANGE_MAX, OBSERVED_BEAMS, REDUCTIONS, SCAN_BEAMS
from domain.task import OBS_SIZE

log = logging.getLogger(__name__)

FORMAT = "arena-q-model"
FORMAT_VERSION = 1
MODELS_DIR = Path(__file__).with_name("models")


class ModelError(ValueError):
    """A model file that cannot be read, or that does not fit the task it was asked to drive."""


@dataclass
class QModel:
    """A loaded model: the network in evaluation mode and its metadata."""

    network: nn.Module
    metadata: dict
    source: str = ""
    hash: str = ""  # "sha256:<hex>" of the file it was loaded from ("" for one built in memory)

    @property
    def spec(self) -> NetworkSpec:
        return NetworkSpec.from_dict(self.metadata["network"])

    @property
    def algorithm(self) -> str:
        return self.metadata["algorithm"]

    @property
    def world(self) -> str:
        return self.metadata["world"]


def observation_spec(reduction: str = "beam") -> dict:
    """What the 26 inputs are (one definition: domain.scan, domain.task); ``reduction`` says how a scan
    becomes the 24 ranges (domain.scan.REDUCTIONS)."""
    return {"size": OBS_SIZE, "beams": [int(b) for b in OBSERVED_BEAMS], "scan_beams": SCAN_BEAMS,
            "range_max": float(OBS_RANGE_MAX), "reduction": reduction,
            "layout": "ranges (m), heading to goal (rad), distance to goal (m)"}


def reduction_of(model: QModel) -> str:
    """How ``model`` reads a scan: ``beam`` for files written before the key existed (the stage models)."""
    return model.metadata.get("observation", {}).get("reduction", "beam")


def action_spec(task) -> dict:
    """The discrete action set of ``task`` (a domain.task.TaskConfig)."""
    return {"angular_z": [float(a) for a in task.actions], "linear_x": float(task.linear_speed), "dt": float(task.dt)}


def shipped_models() -> list[str]:
    return sorted(p.stem for p in MODELS_DIR.glob("*.pt"))


def resolve_model_path(name_or_path: str | Path) -> Path:
    """``ddqn_stage2`` -> the shipped file; anything else is a path."""
    text = str(name_or_path)
    if text in shipped_models():
        return MODELS_DIR / f"{text}.pt"
    path = Path(text).expanduser()
    if path.is_dir() and (path / "model.pt").exists():  # a training run directory
        path = path / "model.pt"
    if not path.is_file():
        names = ", ".join(shipped_models()) or "none"
        raise ModelError(f"{text}: no such model file (shipped models: {names}; or a path or a run directory)")
    return path


def save_model(path: Path, network: nn.Module, metadata: dict) -> None:
    """Write weights as float32 with ``metadata``; atomic, so a crash never leaves half a file."""
    weights = {k: v.detach().to(torch.float32).cpu().clone() for k, v in network.state_dict().items()}
    payload = {"metadata": {"format": FORMAT, "format_version": FORMAT_VERSION, **metadata}, "weights": weights}
    replace_atomically(Path(path), lambda tmp: torch.save(payload, tmp))


def load_model(name_or_path: str | Path) -> QModel:
    """Load and self-check a model file (its weights must fit its own recorded network shape)."""
    path = resolve_model_path(name_or_path)
    try:
        digest = hashlib.sha256(path.read_bytes()).hexdigest()
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # pickle, zip and torch errors alike
        raise ModelError(f"{path}: not a readable model file ({type(exc).__name__}: {exc})") from None
    meta = payload.get("metadata") if isinstance(payload, dict) else None
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        raise ModelError(f"{path}: not an arena model file (no '{FORMAT}' metadata)")
    if meta.get("format_version") != FORMAT_VERSION:
        raise ModelError(f"{path}: model format version {meta.get('format_version')}, this arena reads {FORMAT_VERSION}")
    try:
        spec = NetworkSpec.from_dict(meta["network"])
        network = build_q_network(spec)
        network.load_state_dict(payload["weights"])
    except (KeyError, TypeError, ValueError, RuntimeError) as exc:
        raise ModelError(f"{path}: weights do not match the recorded network {meta.get('network')}: {exc}") from None
    network.eval()
    for p in network.parameters():
        p.requires_grad_(False)
    return QModel(network, meta, str(path), f"sha256:{digest}")


def check_model(model: QModel, task, world_name: str | None = None) -> None:
    """Refuse ``model`` for ``task`` if observation, actions or network do not match; warn on another world."""
    meta, where = model.metadata, model.source or "model"
    obs_now, obs_then = observation_spec(reduction_of(model)), meta.get("observation", {})
    if obs_now["reduction"] not in REDUCTIONS:
        raise ModelError(f"{where}: unknown observation reduction {obs_now['reduction']!r}")
    for key in ("size", "beams", "scan_beams", "range_max"):
        if obs_then.get(key) != obs_now[key]:
            raise ModelError(f"{where}: observation {key} is {obs_then.get(key)}, the task's is {obs_now[key]}")
    act_now, act_then = action_spec(task), meta.get("actions", {})
    for key in ("angular_z", "linear_x"):
        if act_then.get(key) != act_now[key]:
            raise ModelError(f"{where}: action {key} is {act_then.get(key)}, the task's is {act_now[key]}")
    spec = model.spec
    if spec.obs_size != obs_now["size"] or spec.n_actions != len(act_now["angular_z"]):
        raise ModelError(f"{where}: network maps {spec.obs_size} inputs to {spec.n_actions} actions, the task "
                         f"needs {obs_now['size']} -> {len(act_now['angular_z'])}")
    if world_name is not None and meta.get("world") != world_name:
        log.warning("%s was trained on world %r, now used on %r", where, meta.get("world"), world_name)
