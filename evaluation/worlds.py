"""Which worlds a session may name, and its plan: goals checked against the world, and with several models
the order that assigns each trial its model."""

from __future__ import annotations

import secrets
from pathlib import Path

from domain import counterbalance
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
    """The session's plan: its goals (default: the world's evaluation goals), each inside the arena; with
    several models their counterbalanced assignment (ABBA by default; a random order without a seed gets a
    drawn one, stored with the plan so the order can be reproduced)."""
    world = find_world(spec.world, worlds_dir)
    goals = spec.goals or [Point(x=x, y=y) for x, y in world.evaluation_goals]
    for i, g in enumerate(goals):
        if not world.bounds.contains(g.x, g.y):
            b = world.bounds
            raise WorldError(f"goal {i} ({g.x}, {g.y}) is outside world {world.name!r} "
                             f"(x in [{b.xmin}, {b.xmax}], y in [{b.ymin}, {b.ymax}])")
    if not spec.models:
        return Plan(goals=goals, trials_per_goal=spec.trials_per_goal)
    order = spec.order or "abba"
    seed = spec.order_seed
    if order == "random" and seed is None:
        seed = secrets.randbelow(counterbalance.MAX_SEED + 1)
    assignment = counterbalance.assignment(order, len(goals), spec.trials_per_goal, len(spec.models), seed)
    return Plan(goals=goals, trials_per_goal=spec.trials_per_goal, models=spec.models, order=order, order_seed=seed,
                assignment=assignment)
