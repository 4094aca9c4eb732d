"""Worlds a session may name, and their geometry for the dashboard's maps."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, HTTPException, Path, status

from domain.world import World
from evaluation.api.deps import READ_NO_QUERY, SettingsDep, errors
from evaluation.schemas import WorldName
from evaluation.worlds import available_worlds, find_world

router = APIRouter(prefix="/worlds", tags=["worlds"])


@router.get("", dependencies=READ_NO_QUERY, responses=errors(401, 422))
def list_worlds(settings: SettingsDep) -> list[str]:
    """Names a session may use: the shipped worlds and those in the service's --worlds-dir."""
    return available_worlds(settings.worlds_dir)


@router.get("/{name}", dependencies=READ_NO_QUERY, responses=errors(401, 404, 422))
def get_world(name: Annotated[WorldName, Path(description="world name")], settings: SettingsDep) -> World:
    """The world as its YAML file describes it (metres, world frame: x right, y up, yaw counter-clockwise)."""
    available = available_worlds(settings.worlds_dir)
    if name not in available:
        raise HTTPException(status.HTTP_404_NOT_FOUND, detail=f"unknown world {name!r}; available: {', '.join(available)}")
    return find_world(name, settings.worlds_dir)
