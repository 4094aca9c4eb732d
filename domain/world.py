"""Worlds as data: YAML files describing an arena, validated on load.

A world is everything the simulator, the renderer, the tracker and the evaluation service need to know
about an arena: its walls (oriented boxes), cylinders, the spawn pose, where goals are drawn, and the
floor reference markers the overhead tracker uses to map image pixels onto the floor.

``load_world("stage2")`` loads a shipped world; ``load_world("path/to/arena.yaml")`` loads a user's file.
A malformed file raises :class:`WorldError` naming the file, the field and what was expected; so does a
spawn or evaluation goal outside the bounds or nearer than ``training_goals.clearance`` to an obstacle.
The shipped worlds are ``domain/worlds/*.yaml`` (:data:`WORLDS_DIR`: stage1-4) and the generated held-out
set ``domain/worlds/held_out/*.yaml`` (written by ``sim.procgen``).
"""

from __future__ import annotations

import math
from functools import cached_property
from pathlib import Path
from typing import Annotated

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from domain.geometry import Obstacles
from domain.yaml_file import read_yaml

WORLDS_DIR = Path(__file__).with_name("worlds")

Vec2 = Annotated[list[float], Field(min_length=2, max_length=2)]
Positive = Annotated[float, Field(gt=0)]


class WorldError(ValueError):
    """A world file could not be read or is not a valid world."""


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class Bounds(_Strict):
    """The arena's free interior (inner wall faces): leaving it means the robot left the arena."""

    xmin: float
    xmax: float
    ymin: float
    ymax: float

    @model_validator(mode="after")
    def _ordered(self) -> Bounds:
        if not (self.xmin < self.xmax and self.ymin < self.ymax):
            raise ValueError("expected xmin < xmax and ymin < ymax")
        return self

    def contains(self, x: float, y: float, margin: float = 0.0) -> bool:
        return (self.xmin + margin <= x <= self.xmax - margin) and (self.ymin + margin <= y <= self.ymax - margin)


class Pose2D(_Strict):
    x: float
    y: float
    yaw: float = 0.0  # radians


class Box(_Strict):
    """An oriented rectangle: a wall segment or a box obstacle."""

    center: Vec2
    size: Annotated[list[Positive], Field(min_length=2, max_length=2)]
    yaw_deg: float = 0.0

    def corners(self) -> np.ndarray:
        """The four corners (4, 2), counter-clockwise."""
        hx, hy = self.size[0] / 2, self.size[1] / 2
        c, s = math.cos(math.radians(self.yaw_deg)), math.sin(math.radians(self.yaw_deg))
        local = np.array([[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy]])
        rot = np.array([[c, -s], [s, c]])
        return local @ rot.T + np.asarray(self.center)


class Cylinder(_Strict):
    center: Vec2
    radius: Positive


class GoalRegion(_Strict):
    """Training goals are drawn uniformly in this rectangle, keeping ``clearance`` from every obstacle."""

    xmin: float
    xmax: float
    ymin: float
    ymax: float
    clearance: Annotated[float, Field(ge=0)] = 0.3

    @model_validator(mode="after")
    def _ordered(self) -> GoalRegion:
        if not (self.xmin < self.xmax and self.ymin < self.ymax):
            raise ValueError("expected xmin < xmax and ymin < ymax")
        return self


class Marker(_Strict):
    """A fiducial fixed flat on the floor; ``center`` is its centre, ``yaw_deg`` the rotation of its x edge."""

    id: Annotated[int, Field(ge=0)]
    center: Vec2
    yaw_deg: float = 0.0

    def corners(self, size: float) -> np.ndarray:
        """Corners (4, 2) in OpenCV's ArUco order: top-left, top-right, bottom-right, bottom-left as seen
        from above with the marker's x axis to the right and its y axis up."""
        h = size / 2
        c, s = math.cos(math.radians(self.yaw_deg)), math.sin(math.radians(self.yaw_deg))
        local = np.array([[-h, h], [h, h], [h, -h], [-h, -h]])
        rot = np.array([[c, -s], [s, c]])
        return local @ rot.T + np.asarray(self.center)


class MarkerSet(_Strict):
    dictionary: str = "DICT_APRILTAG_36h11"
    size: Positive = 0.15  # black-square side, metres
    items: list[Marker] = []

    @model_validator(mode="after")
    def _unique(self) -> MarkerSet:
        ids = [m.id for m in self.items]
        if len(ids) != len(set(ids)):
            raise ValueError(f"expected unique marker ids, got {ids}")
        return self


class CameraMount(_Strict):
    """Where the simulated overhead camera hangs: above ``center`` (default: the arena's centre)."""

    height: Positive = 2.8
    center: Vec2 | None = None
    yaw_deg: float = 0.0


class World(_Strict):
    name: str
    description: str = ""
    bounds: Bounds
    spawn: Pose2D
    walls: list[Box] = []
    cylinders: list[Cylinder] = []
    training_goals: GoalRegion
    evaluation_goals: Annotated[list[Vec2], Field(min_length=1)]
    markers: MarkerSet = MarkerSet()
    camera: CameraMount = CameraMount()
    source: str = Field(default="", exclude=True)  # the file it was loaded from

    @cached_property
    def segments(self) -> np.ndarray:
        """Every box edge as a segment (S, 4): x0, y0, x1, y1, four per box in the box's counter-clockwise
        corner order (ray casting and clearance rely on that order). Read-only."""
        segs = []
        for box in self.walls:
            c = box.corners()
            for i in range(4):
                segs.append([*c[i], *c[(i + 1) % 4]])
        return _read_only(np.asarray(segs, dtype=np.float64).reshape(-1, 4))

    @cached_property
    def circles(self) -> np.ndarray:
        """Every cylinder (C, 3): cx, cy, r. Read-only."""
        rows = [[*c.center, c.radius] for c in self.cylinders]
        return _read_only(np.asarray(rows, dtype=np.float64).reshape(-1, 3))

    @cached_property
    def obstacles(self) -> Obstacles:
        """The obstacles as batched-geometry arrays, built once per world."""
        return Obstacles.of(self)

    @property
    def camera_center(self) -> tuple[float, float]:
        if self.camera.center is not None:
            return tuple(self.camera.center)
        b = self.bounds
        return ((b.xmin + b.xmax) / 2, (b.ymin + b.ymax) / 2)

    def clearance(self, x: float, y: float) -> float:
        """Distance from a point to the nearest obstacle surface (negative inside a box or cylinder)."""
        return float(self.obstacles.clearance(np.array([[x, y]]))[0])


def _read_only(array: np.ndarray) -> np.ndarray:
    array.setflags(write=False)
    return array


def _check_free_space(world: World, source: str) -> None:
    """The spawn and every evaluation goal must lie inside the bounds with the goals' clearance from every
    obstacle, or episodes would start in (or aim at) a collision."""
    need = world.training_goals.clearance
    places = [("spawn", (world.spawn.x, world.spawn.y))]
    places += [(f"evaluation_goals.{i}", tuple(g)) for i, g in enumerate(world.evaluation_goals)]
    for field, (x, y) in places:
        if not world.bounds.contains(x, y):
            raise WorldError(f"{source}: field '{field}': ({x}, {y}) lies outside the bounds")
        free = world.clearance(x, y)
        if free < need:
            raise WorldError(
                f"{source}: field '{field}': ({x}, {y}) is {free:.3f} m from the nearest obstacle, "
                f"expected at least training_goals.clearance = {need} m"
            )


def _field_path(loc: tuple) -> str:
    return ".".join(str(p) for p in loc) or "<root>"


def parse_world(data: object, source: str = "<memory>") -> World:
    """Validate a decoded YAML mapping as a world."""
    if not isinstance(data, dict):
        raise WorldError(f"{source}: expected a mapping at the top level, got {type(data).__name__}")
    try:
        world = World.model_validate({**data, "source": source})
    except ValidationError as exc:
        lines = [f"{source}: invalid world file"]
        for err in exc.errors():
            got = err.get("input")
            got_text = "" if isinstance(got, dict) else f" (got {got!r})"
            lines.append(f"  field '{_field_path(err['loc'])}': {err['msg']}{got_text}")
        raise WorldError("\n".join(lines)) from None
    _check_free_space(world, source)
    return world


def shipped_worlds() -> list[str]:
    return sorted(p.stem for p in WORLDS_DIR.glob("*.yaml"))


def resolve_world_path(name_or_path: str | Path) -> Path:
    """``stage2`` -> the shipped file; anything else is a path."""
    text = str(name_or_path)
    if text in shipped_worlds():
        return WORLDS_DIR / f"{text}.yaml"
    path = Path(text).expanduser()
    if not path.exists():
        raise WorldError(f"{text}: no such world (shipped: {', '.join(shipped_worlds())}; or give a YAML path)")
    return path


def load_world(name_or_path: str | Path | World) -> World:
    """Load a shipped world by name or a user's world file by path (a World passes through)."""
    if isinstance(name_or_path, World):
        return name_or_path
    path = resolve_world_path(name_or_path)
    return parse_world(read_yaml(path, WorldError), source=str(path))
