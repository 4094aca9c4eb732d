"""Which worlds a session may name, and its plan's goals checked against the world."""

from __future__ import annotations

from pathlib import Path

from domain.world import World, WorldError, load_world, shipped_worlds
from evaluation.schemas import Plan, Point, SessionCreate


def available_worlds(worlds_dir: Path | None) -> list[str]:
    extra = sorted(p.stem for p in worlds_dir.glob("*.yaml")) if worlds_dir and worlds_dir.is_dir() else []
    return sorted(set(shipped_worlds()) | set(extra))


def find_world(name: str, worlds_dir: Path | None) -> World:
    """A shipped world, or ``<worlds_dir>/<name>.yaml``; never an arbitrary path from a client."""
    if name in shipped_worlds():
        return load_world(name)
    path = worlds_dir / f"{name}.yaml" if worlds_dir else None
    if path is None or not path.is_file():
        raise WorldError(f"unknown world {name!r}; available: {', '.join(available_worlds(worlds_dir))}")
    return load_world(path)


def resolve_plan(spec: SessionCreate, worlds_dir: Path | None) -> Plan:
    """The session's plan: its goals (default: the world's evaluation goals), each inside the arena."""
    world = find_world(spec.world, worlds_dir)
    goals = spec.goals or [Point(x=x, y=y) for x, y in world.evaluation_goals]
    for i, g in enumerate(goals):
        if not world.bounds.contains(g.x, g.y):
            b = world.bounds
            raise WorldError(f"goal {i} ({g.x}, {g.y}) is outside world {world.name!r} "
                             f"(x in [{b.xmin}, {b.xmax}], y in [{b.ymin}, {b.ymax}])")
    return Plan(goals=goals, trials_per_goal=spec.trials_per_goal)
