"""Experience replay: a fixed-capacity numpy ring of transitions, filled in batches from N env copies.

``terminal`` is 1 only where the episode *terminated* (goal or collision). A time-limit truncation is
stored with ``terminal = 0`` so its target bootstraps from the next state, as the paper's released code
does too (storing it as terminal would teach the network that the 500th step is worth nothing).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch


@dataclass
class Batch:
    obs: torch.Tensor        # (B, obs) float32
    action: torch.Tensor     # (B,) int64
    reward: torch.Tensor     # (B,) float32
    next_obs: torch.Tensor   # (B, obs) float32
    terminal: torch.Tensor   # (B,) float32, 1 where the episode terminated


class ReplayBuffer:
    """Ring buffer; once full, the oldest transitions are overwritten."""

    def __init__(self, capacity: int, obs_size: int, seed: int = 0) -> None:
        if capacity < 1:
            raise ValueError(f"replay capacity must be >= 1, got {capacity}")
        self.capacity = int(capacity)
        self.obs = np.zeros((self.capacity, obs_size), dtype=np.float32)
        self.next_obs = np.zeros((self.capacity, obs_size), dtype=np.float32)
        self.action = np.zeros(self.capacity, dtype=np.int64)
        self.reward = np.zeros(self.capacity, dtype=np.float32)
        self.terminal = np.zeros(self.capacity, dtype=np.float32)
        self.cursor = 0   # next slot to write
        self.size = 0
        self.rng = np.random.default_rng(seed)

    def __len__(self) -> int:
        return self.size

    def add(self, obs: np.ndarray, action: np.ndarray, reward: np.ndarray, next_obs: np.ndarray,
            terminal: np.ndarray) -> None:
        """Append a batch of transitions (leading dimension = number of transitions)."""
        n = len(action)
        if n > self.capacity:  # only the newest ones would survive anyway
            sl = slice(n - self.capacity, n)
            obs, action, reward, next_obs, terminal = obs[sl], action[sl], reward[sl], next_obs[sl], terminal[sl]
            n = self.capacity
        idx = (self.cursor + np.arange(n)) % self.capacity
        self.obs[idx] = obs
        self.action[idx] = action
        self.reward[idx] = reward
        self.next_obs[idx] = next_obs
        self.terminal[idx] = terminal
        self.cursor = int((self.cursor + n) % self.capacity)
        self.size = min(self.size + n, self.capacity)

    def sample(self, batch_size: int) -> Batch:
        """A uniform sample with replacement."""
        if self.size == 0:
            raise ValueError("cannot sample from an empty replay buffer")
        idx = self.rng.integers(0, self.size, size=batch_size)
        return Batch(torch.from_numpy(self.obs[idx]), torch.from_numpy(self.action[idx]),
                     torch.from_numpy(self.reward[idx]), torch.from_numpy(self.next_obs[idx]),
                     torch.from_numpy(self.terminal[idx]))

    # --- persistence (part of a training checkpoint) ---------------------------------------------------

    def save(self, path: Path) -> None:
        """Write the filled part, the cursor and the sampler's RNG state (uncompressed: fast to write)."""
        n = self.size
        with open(path, "wb") as f:
            np.savez(f, obs=self.obs[:n], next_obs=self.next_obs[:n], action=self.action[:n],
                     reward=self.reward[:n], terminal=self.terminal[:n],
                     meta=np.array([self.capacity, self.cursor, self.size], dtype=np.int64),
                     rng=np.frombuffer(json.dumps(self.rng.bit_generator.state).encode(), dtype=np.uint8))

    def load(self, path: Path) -> None:
        with np.load(path) as data:
            capacity, cursor, size = (int(v) for v in data["meta"])
            if capacity != self.capacity or data["obs"].shape[1] != self.obs.shape[1]:
                raise ValueError(f"{path}: replay buffer of capacity {capacity} x {data['obs'].shape[1]} does "
                                 f"not match this run's {self.capacity} x {self.obs.shape[1]}")
            for name in ("obs", "next_obs", "action", "reward", "terminal"):
                getattr(self, name)[:size] = data[name]
            self.cursor, self.size = cursor, size
            self.rng.bit_generator.state = json.loads(bytes(data["rng"]).decode())

