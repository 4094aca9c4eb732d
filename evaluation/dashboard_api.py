"""Read-only endpoints the dashboard needs beyond the core API: world geometry for its maps, and each
trial's trajectory as a CSV download."""

from __future__ import annotations

import csv
import io
from typing import Annotated

from fastapi import APIRouter, HTTPException, Path, Request, status

from evaluation.api.deps import READ, StoreDep, TrialId, errors
from evaluation.api.results import CSVResponse
from evaluation.schemas import WorldName
from evaluation.worlds import available_worlds, find_world
from domain.world import World

router = APIRouter(tags=["dashboard"])
TRAJECTORY_COLUMNS = ["trial_id", "t", "x", "y", "yaw", "source"]


@router.get("/worlds", dependencies=READ, responses=errors(401))
def list_worlds(request: Request) -> list[str]:
    """Names a session may use: the shipped worlds and those in the service's --worlds-dir."""
    return available_worlds(request.app.state.settings.worlds_dir)


@router.get("/worlds/{name}", dependencies=READ, responses=errors(401, 404, 422))
def get_world(name: Annotated[WorldName, Path(description="world name")], request: Request) -> World:
    """The world as its YAML file describes it (metres, world frame: x right, y up, yaw counter-clockwise)."""
    worlds_dir = request.app.state.settings.worlds_dir
    if name not in available_worlds(worlds_dir):
        raise HTTPException(status.HTTP_404_NOT_FOUND, detail=f"unknown world {name!r}; available: "
                            f"{', '.join(available_worlds(worlds_dir))}")
    return find_world(name, worlds_dir)


@router.get("/trials/{trial_id}/trajectory.csv", response_class=CSVResponse, dependencies=READ,
            responses=errors(401, 404, 422))
def trajectory_csv(trial_id: TrialId, store: StoreDep) -> CSVResponse:
    """The trial's recorded poses, one row each (``t`` in seconds since the UNIX epoch, metres, radians)."""
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(TRAJECTORY_COLUMNS)
    for s in store.trajectory(trial_id):
        writer.writerow([trial_id, s.t, s.x, s.y, s.yaw, s.source])
    return CSVResponse(out.getvalue(),
                       headers={"Content-Disposition": f'attachment; filename="trial-{trial_id}-trajectory.csv"'})
