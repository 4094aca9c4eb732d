"""Q-networks: a plain MLP from the 26-float observation to one Q-value per action.

Two architectures matter for the reproduction: the paper's text (three hidden layers of 256, ReLU) and the
released code's variant (two hidden layers of 256, dropout 0.2 before the output layer). Both are a
:class:`NetworkSpec`, which is stored in every model file so a model is rebuilt exactly as trained.
"""

from __future__ import annotations

from typing import Annotated

import numpy as np
import torch
from pydantic import Field
from torch import nn

from domain.config import FrozenConfig
from domain.task import OBS_SIZE

N_ACTIONS = 5


class NetworkSpec(FrozenConfig):
    """Shape of a Q-network; ``dropout`` > 0 inserts a Dropout layer before the output layer."""

    obs_size: int = Field(OBS_SIZE, ge=1)
    n_actions: int = Field(N_ACTIONS, ge=1)
    hidden: Annotated[tuple[Annotated[int, Field(ge=1)], ...], Field(min_length=1)] = (256, 256, 256)
    dropout: float = Field(0.0, ge=0.0, lt=1.0)

    def to_dict(self) -> dict:
        return self.model_dump(mode="json")

    @classmethod
    def from_dict(cls, data: dict) -> NetworkSpec:
        """From a model file's or a run's ``network``: shape keys required, ``dropout`` 0 where missing,
        other keys ignored."""
        return cls(obs_size=data["obs_size"], n_actions=data["n_actions"], hidden=data["hidden"],
                   dropout=data.get("dropout", 0.0))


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
