"""Overestimation, logged during training: what the online network believes a visited state is worth
beside the discounted return the agent actually got from it (van Hasselt et al. 2016, Fig. 3).

DDQN exists to remove DQN's overestimation; this log shows whether the effect is there. For every counted
episode, ``values.csv`` (:data:`agent.run_files.VALUES`) gets (one row, flushed as written):

- ``q_max_mean``: the mean over the episode's states of ``max_a Q_online(s, a)``, taken from the very forward
  pass that chose the action (no extra cost), so each state is valued by the network of its own step;
- ``return_mean``: the mean over the same states of the discounted return ``G_t = sum_k gamma^k r_(t+k)``
  actually obtained until the episode ended.

Read them as van Hasselt et al. do, with two caveats the report states: the return is that of the
epsilon-greedy behaviour, not of the greedy policy Q estimates (early in training it understates the greedy
value), and a timeout cuts the return short where Q bootstraps past it.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.signal import lfilter

from agent.csv_log import CsvLog, read_rows

COLUMNS = ["episode", "env_steps", "outcome", "q_max_mean", "return_mean"]


@dataclass(frozen=True)
class ValueRecord:
    episode: int
    env_steps: int
    outcome: str
    q_max_mean: float
    return_mean: float


def discounted_returns(rewards: np.ndarray, gamma: float) -> np.ndarray:
    """``G_t = r_t + gamma * G_(t+1)`` for every step of one episode (``G`` after its last step is 0)."""
    rewards = np.asarray(rewards, dtype=np.float64)
    return lfilter([1.0], [1.0, -gamma], rewards[::-1])[::-1]


def episode_values(q_max: list[float], rewards: list[float], gamma: float) -> tuple[float, float]:
    """(mean max-Q, mean discounted return) over the states of one episode."""
    return float(np.mean(q_max)), float(np.mean(discounted_returns(np.array(rewards), gamma)))


class ValuesLog(CsvLog):
    """Appends to ``path``; ``keep=n`` keeps only rows of the first ``n`` episodes (on resume the checkpoint
    is the truth, as for ``episodes.csv``)."""

    def __init__(self, path: Path, keep: int = 0) -> None:
        rows = [r for r in read_values(path) if r.episode < keep] if keep and Path(path).exists() else []
        super().__init__(path, COLUMNS, rows)


def _parse(row: dict[str, str]) -> ValueRecord:
    return ValueRecord(int(row["episode"]), int(row["env_steps"]), row["outcome"], float(row["q_max_mean"] or "nan"),
                       float(row["return_mean"] or "nan"))


def read_values(path: Path) -> list[ValueRecord]:
    """The rows of a run's ``values.csv``; raises ValueError naming the file on a malformed one."""
    return read_rows(path, COLUMNS, _parse, "a value log")
