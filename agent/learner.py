"""DQN and DDQN: one learner, one switch.

The two algorithms differ only in how the value of the next state is estimated (``next_state_value``):

* DQN:  ``max_a Q_target(s', a)``: the target network both selects and evaluates the action.
* DDQN: ``Q_target(s', argmax_a Q_online(s', a))``: the online network selects, the target evaluates,
  which removes DQN's overestimation bias (van Hasselt et al., 2016).

Everything else (loss, optimiser, hard target updates, gradient clipping) is shared: :class:`LearnerConfig`
holds it, and the switch is the run's algorithm (``TrainConfig.algo``, stored once), handed to
:class:`Learner` as ``double``.
"""

from __future__ import annotations

from typing import Literal, get_args

import torch
from pydantic import Field
from torch import nn
from torch.nn import functional as F

from agent.networks import NetworkSpec, build_q_network
from agent.replay import Batch
from domain.config import FrozenConfig

Algorithm = Literal["dqn", "ddqn"]
ALGORITHMS: tuple[str, ...] = get_args(Algorithm)


def is_double(algo: str) -> bool:
    """True for DDQN: decouple action selection (online net) from evaluation (target net)."""
    return algo == "ddqn"


class LearnerConfig(FrozenConfig):
    lr: float = Field(2.5e-4, gt=0)
    lr_final: float | None = Field(None, gt=0)  # anneal linearly from lr to this over the run; None: constant lr
    gamma: float = Field(0.99, ge=0.0, le=1.0)
    loss: Literal["mse", "huber"] = "mse"  # "mse" (the paper's released PyTorch code) or "huber"
    grad_clip: float | None = None  # max global gradient norm; None: no clipping
    target_update: int = Field(2000, ge=1)  # gradient updates between hard copies online -> target


def next_state_value(online: nn.Module, target: nn.Module, next_obs: torch.Tensor, double: bool) -> torch.Tensor:
    """V(s') used in the TD target; the single place where DQN and DDQN differ."""
    q_target = target(next_obs)
    if double:
        best = online(next_obs).argmax(dim=1, keepdim=True)
    else:
        best = q_target.argmax(dim=1, keepdim=True)
    return q_target.gather(1, best).squeeze(1)


def td_target(reward: torch.Tensor, terminal: torch.Tensor, next_value: torch.Tensor, gamma: float) -> torch.Tensor:
    """r + gamma * V(s') where the episode continues (time-limit truncations included), r where it terminated."""
    return reward + gamma * (1.0 - terminal) * next_value


class Learner:
    """Online and target Q-networks with their optimiser; ``double``: DDQN's target (else DQN's)."""

    def __init__(self, spec: NetworkSpec, config: LearnerConfig, *, double: bool, seed: int = 0) -> None:
        torch.manual_seed(seed)
        self.spec, self.config, self.double = spec, config, double
        self.online = build_q_network(spec)
        self.target = build_q_network(spec)
        self.target.load_state_dict(self.online.state_dict())
        self.target.eval()
        for p in self.target.parameters():
            p.requires_grad_(False)
        self.optimizer = torch.optim.Adam(self.online.parameters(), lr=config.lr, fused=True)
        self.updates = 0

    @torch.no_grad()
    def greedy_actions(self, obs: torch.Tensor) -> torch.Tensor:
        """argmax_a Q_online(obs, a) for a batch, in evaluation mode (no dropout)."""
        return self.greedy_with_values(obs)[0]

    @torch.no_grad()
    def greedy_with_values(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(argmax_a, max_a) of Q_online(obs, a) from one forward pass, in evaluation mode (no dropout)."""
        self.online.eval()
        best = self.online(obs).max(dim=1)
        return best.indices, best.values

    def update(self, batch: Batch) -> float:
        """One gradient step on a batch; returns the loss. Copies online -> target every ``target_update``."""
        cfg = self.config
        with torch.no_grad():
            self.online.eval()
            next_value = next_state_value(self.online, self.target, batch.next_obs, self.double)
            target = td_target(batch.reward, batch.terminal, next_value, cfg.gamma)
        self.online.train()
        q = self.online(batch.obs).gather(1, batch.action.unsqueeze(1)).squeeze(1)
        loss = F.mse_loss(q, target) if cfg.loss == "mse" else F.smooth_l1_loss(q, target)
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        if cfg.grad_clip is not None:
            nn.utils.clip_grad_norm_(self.online.parameters(), cfg.grad_clip)
        self.optimizer.step()
        self.updates += 1
        if self.updates % cfg.target_update == 0:
            self.sync_target()
        return float(loss.detach())

    def anneal(self, fraction: float) -> float:
        """Set the learning rate for a run ``fraction`` (0-1) done; returns it. Annealing settles the
        policy at the end of a short run instead of leaving it mid-oscillation."""
        cfg = self.config
        lr = cfg.lr if cfg.lr_final is None else cfg.lr + (cfg.lr_final - cfg.lr) * min(max(fraction, 0.0), 1.0)
        for group in self.optimizer.param_groups:
            group["lr"] = lr
        return lr

    def sync_target(self) -> None:
        self.target.load_state_dict(self.online.state_dict())

    def state_dict(self) -> dict:
        return {"online": self.online.state_dict(), "target": self.target.state_dict(),
                "optimizer": self.optimizer.state_dict(), "updates": self.updates}

    def load_state_dict(self, state: dict) -> None:
        self.online.load_state_dict(state["online"])
        self.target.load_state_dict(state["target"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.updates = int(state["updates"])
