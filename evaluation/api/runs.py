"""Training runs, read-only, for the dashboard's training curves (the paper's Fig. 4: reward and success
per episode).

A run is a directory inside the runs folder (``Settings.runs_dir``: ``ARENA_RUNS_DIR``, default ``./runs``,
where ``arena train`` writes) holding ``episodes.csv`` (see :mod:`agent.metrics`) and usually ``config.json`` (the
``TrainConfig``). Runs are found up to three levels deep and named by their path relative to the folder;
only names the scan found are served, so no request can read a file outside the folder.
"""

from __future__ import annotations

import csv
import json
from datetime import UTC, datetime
from pathlib import Path

from fastapi import APIRouter, HTTPException, status
from pydantic import BaseModel, Field

from agent.metrics import read_metrics
from agent.run_files import CONFIG, METRICS
from domain.json_safe import finite
from evaluation.api.deps import READ_NO_QUERY, SettingsDep, errors

PATTERNS = [f"*/{METRICS}", f"*/*/{METRICS}", f"*/*/*/{METRICS}"]

router = APIRouter(prefix="/runs", tags=["training runs"])


class RunOut(BaseModel):
    name: str = Field(description="path of the run directory relative to the runs folder")
    algorithm: str | None
    world: str | None
    seed: int | None
    preset: str | None
    episodes_planned: int | None
    episodes_done: int
    modified_at: datetime = Field(description="when episodes.csv last changed (a run in progress keeps changing)")


class EpisodesOut(BaseModel):
    """One run's episodes as columns, ready to plot."""

    run: RunOut
    episode: list[int]
    reward: list[float | None] = Field(description="the episode's return (sum of rewards); null where the file "
                                               "holds NaN or infinity")
    outcome: list[str] = Field(description="success, collision or timeout")
    steps: list[int]
    epsilon: list[float | None] = Field(description="null where the file holds NaN or infinity")


def _config(run_dir: Path) -> dict:
    try:
        data = json.loads((run_dir / CONFIG).read_text())
    except (OSError, ValueError):
        return {}
    return data if isinstance(data, dict) else {}


def _describe(root: Path, metrics: Path) -> RunOut:
    config = _config(metrics.parent)
    with open(metrics, "rb") as f:
        rows = max(0, sum(1 for _ in f) - 1)

    def field(key: str, kind: type):
        value = config.get(key)
        return value if isinstance(value, kind) and not isinstance(value, bool) else None

    return RunOut(name=metrics.parent.relative_to(root).as_posix(), algorithm=field("algo", str),
                  world=field("world", str), seed=field("seed", int), preset=field("preset", str),
                  episodes_planned=field("episodes", int), episodes_done=rows,
                  modified_at=datetime.fromtimestamp(metrics.stat().st_mtime, UTC))


def scan_runs(root: Path) -> dict[str, tuple[Path, RunOut]]:
    """Run name -> (its episodes.csv, its description), for every run inside ``root``; scanned on every
    request, so runs started after the service show up."""
    if not root.is_dir():
        return {}
    real_root = root.resolve()
    found: dict[str, tuple[Path, RunOut]] = {}
    for pattern in PATTERNS:
        for metrics in sorted(root.glob(pattern)):
            if not (metrics.is_file() and metrics.resolve().is_relative_to(real_root)):
                continue
            try:
                run = _describe(root, metrics)
            except OSError:  # removed while we looked
                continue
            found[run.name] = (metrics, run)
    return found


@router.get("", dependencies=READ_NO_QUERY, responses=errors(401, 422))
def list_runs(settings: SettingsDep) -> list[RunOut]:
    """Every training run under the runs folder (``ARENA_RUNS_DIR``, default ./runs), by name."""
    return [run for _, run in sorted(scan_runs(settings.runs_dir).values(), key=lambda item: item[1].name)]


@router.get("/{name:path}/episodes", dependencies=READ_NO_QUERY, responses=errors(401, 404, 422))
def run_episodes(name: str, settings: SettingsDep) -> EpisodesOut:
    """A run's episodes: reward, outcome, steps and exploration rate per episode."""
    found = scan_runs(settings.runs_dir).get(name)
    if found is None:
        raise HTTPException(status.HTTP_404_NOT_FOUND, detail=f"no training run {name!r} under {settings.runs_dir}")
    metrics, run = found
    try:
        records = read_metrics(metrics)
    except (OSError, ValueError, csv.Error) as exc:  # csv.Error: e.g. a field over csv.field_size_limit()
        raise HTTPException(status.HTTP_422_UNPROCESSABLE_CONTENT, detail=f"{metrics.name} of run {name!r}: "
                            f"{str(exc)[:200]}") from None
    return EpisodesOut(run=run, episode=[r.episode for r in records], reward=finite([r.ret for r in records]),
                       outcome=[r.outcome for r in records], steps=[r.steps for r in records],
                       epsilon=finite([r.epsilon for r in records]))
