"""Per-episode training metrics as CSV, one line per finished episode, flushed as it is written.

Columns: ``episode`` (0-based, in finishing order), ``return``, ``outcome`` (success / collision /
timeout: a :class:`domain.task.Outcome`), ``steps``, ``epsilon`` (when the episode ended), ``loss`` (mean
TD loss of the updates made while it ran; empty before learning starts), ``env_steps`` and ``wall_s``
(totals for the run when it ended).
"""

from __future__ import annotations

import csv
import math
from collections import deque
from dataclasses import astuple, dataclass
from pathlib import Path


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


def _fmt(value: object) -> str:
    if isinstance(value, float):
        return "" if math.isnan(value) else f"{value:.6g}"
    return str(value)


class MetricsLog:
    """Appends episodes to ``path``; opening with ``keep=n`` drops rows beyond the first ``n`` (on resume the
    checkpoint is the truth, and episodes finished after it will be played again)."""

    def __init__(self, path: Path, keep: int = 0) -> None:
        self.path = Path(path)
        rows = read_metrics(self.path)[:keep] if keep and self.path.exists() else []
        if keep and len(rows) < keep:
            raise ValueError(f"{self.path}: has {len(rows)} episodes, the checkpoint expects {keep}")
        self._file = open(self.path, "w", newline="", buffering=1)
        self._writer = csv.writer(self._file)
        self._writer.writerow(COLUMNS)
        for row in rows:
            self._writer.writerow([_fmt(v) for v in astuple(row)])
        self._file.flush()

    def write(self, record: EpisodeRecord) -> None:
        self._writer.writerow([_fmt(v) for v in astuple(record)])

    def flush(self) -> None:
        self._file.flush()

    def close(self) -> None:
        self._file.close()


def read_metrics(path: Path) -> list[EpisodeRecord]:
    """Episodes of a run's CSV; raises ValueError naming the file on a malformed one."""
    path = Path(path)
    out = []
    with open(path, newline="") as f:
        reader = csv.DictReader(f)
        if reader.fieldnames != COLUMNS:
            raise ValueError(f"{path}: not a training metrics file (columns {reader.fieldnames})")
        for line, row in enumerate(reader, start=2):
            try:
                values = [row[c] for c in COLUMNS]
                out.append(EpisodeRecord(int(values[0]), float(values[1]), values[2], int(values[3]),
                                         float(values[4]), float(values[5] or "nan"), int(values[6]),
                                         float(values[7])))
            except (TypeError, ValueError) as exc:
                raise ValueError(f"{path}:{line}: malformed metrics row ({exc})") from None
    return out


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
