"""Procedurally generated arenas: the worlds the ``general`` preset trains in, and the held-out test set.

An arena is a rectangle with sides of 3-5 m (non-square), 0-8 obstacles (cylinders of radius 0.08-0.30 m,
boxes, slanted walls, and pockets: two or three boxes joined into an L or a U, the concave trap of the paper's
stage3 that separate obstacles never form), a random spawn and four evaluation goals near the corners. A generated world is kept
only when every point with the goals' clearance (0.3 m) lies in one connected piece of the space the robot
fits through (clearance >= ROBOT_RADIUS + 0.05 m on a 5 cm grid): then a free path joins any start to any
goal. Generation is deterministic for its seed sequence; training worlds draw from ``(TRAINING, run seed,
k)``, the committed held-out worlds from ``(HELD_OUT, i)`` and the validation arenas (for choosing a
training snapshot) from ``(VALIDATION, i)``, so no two sets can coincide.

``arena worlds generate --out DIR --count 20`` writes a held-out set; the committed one lies in
``domain/worlds/held_out/`` (``arena evaluate --worlds held-out`` runs it plus stage1-4).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import yaml
from scipy import ndimage

from domain.world import WORLDS_DIR, World, load_world, parse_world
from sim.kinematics import ROBOT_RADIUS

TRAINING, HELD_OUT, VALIDATION = 1, 2, 3  # first word of each seed sequence
HELD_OUT_DIR = WORLDS_DIR / "held_out"
SIDE = (3.0, 5.0)  # m
MAX_OBSTACLES = 8
CYLINDER_RADIUS = (0.08, 0.30)  # m
GOAL_CLEARANCE = 0.3  # m, as the shipped worlds' training_goals.clearance
PASSAGE = ROBOT_RADIUS + 0.05  # m: clearance the robot needs to drive through a gap
GRID = 0.05  # m
MARKER_CLEARANCE = 0.15  # m: no obstacle over a floor marker (0.15 m tags, 0.2 m from the walls)
WALL = 0.15  # m, outer wall thickness
CORNER_INSET = (0.45, 0.8)  # m from each wall, where the evaluation goals sit


def generate(seed: int | tuple[int, ...] | np.random.SeedSequence, name: str | None = None) -> World:
    """A valid random arena for ``seed`` (retries inside the seed's own stream until one is connected)."""
    seq = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(seed)
    rng = np.random.default_rng(seq)
    label = name or "arena-" + "-".join(str(e) for e in np.atleast_1d(seq.entropy))
    for _ in range(200):
        world = _attempt(rng, label)
        if world is not None:
            return world
    raise RuntimeError(f"{label}: no connected arena in 200 attempts")  # pragma: no cover - never seen


def training_world(run_seed: int, k: int) -> World:
    return generate(np.random.SeedSequence([TRAINING, run_seed, k]), name=f"train-{run_seed}-{k}")


def held_out_world(i: int) -> World:
    return generate(np.random.SeedSequence([HELD_OUT, i]), name=f"held-out-{i:02d}")


def validation_world(i: int) -> World:
    """Arenas for choosing among training snapshots: neither trained on nor part of the held-out test set."""
    return generate(np.random.SeedSequence([VALIDATION, i]), name=f"validation-{i:02d}")


def held_out_paths() -> list[Path]:
    """The committed held-out worlds, in order."""
    return sorted(HELD_OUT_DIR.glob("*.yaml"))


def world_set(name: str) -> list[World]:
    """``held-out``: the committed held-out worlds plus stage1-4; ``validation``: 20 generated arenas of their
    own seed family (for model selection); ``stages``: stage1-3; else one world name or path
    (comma-separated for several)."""
    if name == "held-out":
        return [load_world(p) for p in held_out_paths()] + [load_world(f"stage{i}") for i in range(1, 5)]
    if name == "validation":
        return [validation_world(i) for i in range(20)]
    if name == "stages":
        return [load_world(f"stage{i}") for i in range(1, 4)]
    return [load_world(part) for part in name.split(",") if part]


def write_world(world: World, path: Path, comment: str = "") -> None:
    data = world.model_dump(mode="json", exclude={"source"})
    text = (f"# {comment}\n" if comment else "") + yaml.safe_dump(data, sort_keys=False, default_flow_style=None)
    Path(path).write_text(text)


# ----- one attempt


def _attempt(rng: np.random.Generator, name: str) -> World | None:
    """Obstacles are placed one at a time, each redrawn (up to 20 times) until the arena stays connected and
    the floor markers stay clear, so the drawn count is the count built; then the spawn and the goals."""
    width, height = (float(round(v, 2)) for v in rng.uniform(*SIDE, size=2))
    markers = [(0.2, 0.2), (width - 0.2, 0.2), (width - 0.2, height - 0.2), (0.2, height - 0.2)]
    goals = [_corner_goal(rng, cx, cy, width, height) for cx, cy in ((0, 0), (width, 0), (width, height), (0, height))]
    data = {
        "name": name,
        "description": "",
        "bounds": {"xmin": 0.0, "xmax": width, "ymin": 0.0, "ymax": height},
        "spawn": {"x": 0.0, "y": 0.0, "yaw": 0.0},  # placeholder until the free space is known
        "walls": _outer_walls(width, height),
        "cylinders": [],
        "training_goals": {"xmin": 0.2, "xmax": width - 0.2, "ymin": 0.2, "ymax": height - 0.2,
                           "clearance": GOAL_CLEARANCE},
        "evaluation_goals": goals,
        "markers": {"dictionary": "DICT_APRILTAG_36h11", "size": 0.15,
                    "items": [{"id": 100 + i, "center": list(m)} for i, m in enumerate(markers)]},
        "camera": {"height": round(max(2.8, 0.7 * max(width, height)), 2)},
    }
    keep_clear = np.array(markers + [tuple(g) for g in goals])
    needed = np.r_[np.full(len(markers), MARKER_CLEARANCE), np.full(len(goals), GOAL_CLEARANCE)]
    placed = 0
    goal_cells, xs, ys = _goal_cells(World.model_validate(data), width, height)  # of the accepted arena so far
    for _ in range(int(rng.integers(0, MAX_OBSTACLES + 1))):
        for _ in range(20):
            walls, cylinders = _obstacle(rng, width, height)
            trial = {**data, "walls": data["walls"] + walls, "cylinders": data["cylinders"] + cylinders}
            draft = World.model_validate(trial)
            if not (draft.obstacles.clearance(keep_clear) >= needed).all():
                continue
            cells = _goal_cells(draft, width, height)[0]
            if cells is not None:
                data, placed, goal_cells = trial, placed + 1, cells
                break
    if goal_cells is None:
        return None
    data["description"] = f"generated {width} x {height} m arena, {placed} obstacles"
    gx, gy = np.meshgrid(xs, ys)
    far = np.all([np.hypot(gx - x, gy - y) >= 1.0 for x, y in goals], axis=0)
    free = np.argwhere(goal_cells & far)
    if len(free) == 0:
        return None
    spawn = free[rng.integers(len(free))]
    data["spawn"] = {"x": round(float(xs[spawn[1]]), 3), "y": round(float(ys[spawn[0]]), 3),
                     "yaw": round(float(rng.uniform(-math.pi, math.pi)), 3)}
    return parse_world(data, source=f"<generated {name}>")


def _obstacle(rng: np.random.Generator, width: float, height: float) -> tuple[list[dict], list[dict]]:
    """One obstacle as (walls, cylinders): a cylinder, a box, a slanted wall or a pocket."""
    kind = rng.choice(["cylinder", "box", "slanted wall", "pocket"])
    centre = [round(float(rng.uniform(0.5, width - 0.5)), 3), round(float(rng.uniform(0.5, height - 0.5)), 3)]
    if kind == "cylinder":
        return [], [{"center": centre, "radius": round(float(rng.uniform(*CYLINDER_RADIUS)), 3)}]
    if kind == "pocket":
        return _pocket(rng, centre), []
    if kind == "box":
        size = [round(float(rng.uniform(0.2, 0.8)), 3), round(float(rng.uniform(0.2, 0.6)), 3)]
    else:
        size = [round(float(rng.uniform(0.6, 1.5)), 3), 0.1]
    return [{"center": centre, "size": size, "yaw_deg": round(float(rng.uniform(0, 180)), 1)}], []


def _pocket(rng: np.random.Generator, centre: list[float]) -> list[dict]:
    """A base box with an arm at one end (L) or both (U), the arms splayed by up to 30 degrees: a concave
    pocket 0.6-1.2 m wide and 0.5-1.0 m deep that a policy heading for a goal behind it can drive into."""
    theta = float(rng.uniform(-math.pi, math.pi))
    base, depth, thick = float(rng.uniform(0.6, 1.2)), float(rng.uniform(0.5, 1.0)), float(rng.uniform(0.15, 0.4))
    u, n = np.array([math.cos(theta), math.sin(theta)]), np.array([-math.sin(theta), math.cos(theta)])
    c = np.asarray(centre, float)

    def box(mid: np.ndarray, length: float, direction: np.ndarray) -> dict:
        yaw = math.degrees(math.atan2(direction[1], direction[0])) % 180
        return {"center": [round(float(v), 3) for v in mid], "size": [round(length, 3), round(thick, 3)],
                "yaw_deg": round(yaw, 1)}

    boxes = [box(c, base + thick, u)]
    for side in (1, -1)[: int(rng.integers(1, 3))]:  # the + end always, the - end for a U
        splay = side * float(rng.uniform(-math.pi / 6, math.pi / 6))
        arm = math.cos(splay) * n + math.sin(splay) * u
        root = c + side * u * base / 2
        boxes.append(box(root + arm * (depth / 2), depth + thick / 2, arm))
    return boxes


def _outer_walls(width: float, height: float) -> list[dict]:
    t, r = WALL, lambda v: round(v, 4)
    return [
        {"center": [r(width + t / 2), r(height / 2)], "size": [t, r(height + 2 * t)]},
        {"center": [r(-t / 2), r(height / 2)], "size": [t, r(height + 2 * t)]},
        {"center": [r(width / 2), r(height + t / 2)], "size": [r(width + 2 * t), t]},
        {"center": [r(width / 2), r(-t / 2)], "size": [r(width + 2 * t), t]},
    ]


def _goal_cells(world: World, width: float, height: float):
    """Mask of grid cells with the goals' clearance, all in the robot's one passable component (else None)."""
    xs, ys = np.arange(GRID / 2, width, GRID), np.arange(GRID / 2, height, GRID)
    gx, gy = np.meshgrid(xs, ys)
    clearance = world.obstacles.clearance(np.c_[gx.ravel(), gy.ravel()]).reshape(gx.shape)
    passable, goal_cells = clearance >= PASSAGE, clearance >= GOAL_CLEARANCE
    labels, count = ndimage.label(passable)  # 4-connected
    if not goal_cells.any() or count == 0:
        return None, xs, ys
    parts = np.unique(labels[goal_cells])
    return (goal_cells if len(parts) == 1 else None), xs, ys


def _corner_goal(rng: np.random.Generator, cx: float, cy: float, width: float, height: float) -> list[float]:
    """A goal 0.45-0.8 m from both walls of one corner (obstacles are then kept 0.3 m clear of it)."""
    dx, dy = rng.uniform(*CORNER_INSET, size=2)
    return [round(float(dx if cx == 0 else width - dx), 3), round(float(dy if cy == 0 else height - dy), 3)]
