"""Q-networks: a plain MLP from the 26-float observation to one Q-value per action.

Two architectures matter for the reproduction: the paper's text (three hidden layers of 256, ReLU) and the
released code's variant (two hidden layers of 256, dropout 0.2 before the output layer). Both are a
:class:`NetworkSpec`, which is stored in every model file so a model is rebuilt exactly as trained.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
import torch
from torch import nn

from domain.task import OBS_SIZE

N_ACTIONS = 5


@dataclass(frozen=True)
class NetworkSpec:
    """Shape of a Q-network; ``dropout`` > 0 inserts a Dropout layer before the output layer."""

    obs_size: int = OBS_SIZE
    n_actions: int = N_ACTIONS
    hidden: tuple[int, ...] = (256, 256, 256)
    dropout: float = 0.0

    def __post_init__(self) -> None:
        if self.obs_size < 1 or self.n_actions < 1 or not self.hidden or min(self.hidden) < 1:
            raise ValueError(f"invalid network shape: {self}")
        if not 0.0 <= self.dropout < 1.0:
            raise ValueError(f"dropout must be in [0, 1), got {self.dropout}")

    def to_dict(self) -> dict:
        return {**asdict(self), "hidden": list(self.hidden)}

    @classmethod
    def from_dict(cls, data: dict) -> "NetworkSpec":
        return cls(obs_size=int(data["obs_size"]), n_actions=int(data["n_actions"]),
                   hidden=tuple(int(h) for h in data["hidden"]), dropout=float(data.get("dropout", 0.0)))


PAPER_NETWORK = NetworkSpec()
RELEASED_NETWORK = NetworkSpec(hidden=(256, 256), dropout=0.2)
NETWORKS = {"paper": PAPER_NETWORK, "released": RELEASED_NETWORK}


def build_q_network(spec: NetworkSpec) -> nn.Sequential:
    """The MLP for ``spec``; module indices are stable, so a state dict loads only into the same shape."""
    layers: list[nn.Module] = []
    width = spec.obs_size
    for h in spec.hidden:
        layers += [nn.Linear(width, h), nn.ReLU()]
        width = h
    if spec.dropout > 0:
        layers.append(nn.Dropout(spec.dropout))
    layers.append(nn.Linear(width, spec.n_actions))
    return nn.Sequential(*layers)


def configure_torch_for_cpu(threads: int | None = 1) -> None:
    """Settings that make small-MLP training fast on a CPU.

    Denormal flushing avoids the slow path for tiny floats that Adam's moment estimates produce (about
    +35 % updates/s here); one intra-op thread is fastest for batch-64 matrices and leaves the other core
    to the simulator or to other processes.
    """
    for dtype in (np.float16, np.float32, np.float64):
        np.finfo(dtype)  # cache numpy's float limits first: computed with denormals flushed, they warn
    torch.set_flush_denormal(True)
    if threads is not None:
        torch.set_num_threads(threads)
