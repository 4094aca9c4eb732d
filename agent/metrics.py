"""Per-episode training metrics as CSV, one line per finished episode, flushed as it is written.

Columns: ``episode`` (0-based, in finishing order), ``return``, ``outcome`` (success / collision /
timeout: a :class:`domain.task.Outcome`), ``steps``, ``epsilon`` (when the episode ended), ``loss`` (mean
TD loss of the updates made while it ran; empty before learning starts), ``env_steps`` and ``wall_s``
(totals for the run when it ended).
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from pathlib import Path

from agent.csv_log import CsvLog, read_rows


@dataclass(frozen=True)
class EpisodeRecord:
    episode: int
    ret: float
    outcome: str
    steps: int
    epsilon: float
    loss: float
    env_steps: int
    wall_s: float


COLUMNS = ["episode", "return", "outcome", "steps", "epsilon", "loss", "env_steps", "wall_s"]


class MetricsLog(CsvLog):
    """Appends episodes to ``path``; opening with ``keep=n`` drops rows beyond the first ``n`` (on resume the
    checkpoint is the truth, and episodes finished after it will be played again)."""

    def __init__(self, path: Path, keep: int = 0) -> None:
        rows = read_metrics(path)[:keep] if keep and Path(path).exists() else []
        if keep and len(rows) < keep:
            raise ValueError(f"{path}: has {len(rows)} episodes, the checkpoint expects {keep}")
        super().__init__(path, COLUMNS, rows)


def _parse(row: dict[str, str]) -> EpisodeRecord:
    return EpisodeRecord(int(row["episode"]), float(row["return"]), row["outcome"], int(row["steps"]),
                         float(row["epsilon"]), float(row["loss"] or "nan"), int(row["env_steps"]),
                         float(row["wall_s"]))


def read_metrics(path: Path) -> list[EpisodeRecord]:
    """Episodes of a run's CSV; raises ValueError naming the file on a malformed one."""
    return read_rows(path, COLUMNS, _parse, "a training metrics file")


class RollingSuccess:
    """Success rate over the last ``window`` episodes (the progress bar's figure)."""

    def __init__(self, window: int = 100, history: list[bool] = ()) -> None:
        self._last: deque[bool] = deque((bool(h) for h in history), maxlen=window)

    def history(self) -> list[bool]:
        return list(self._last)

    def add(self, outcome: str) -> None:
        self._last.append(outcome == "success")

    @property
    def rate(self) -> float:
        return sum(self._last) / len(self._last) if self._last else 0.0
