"""A collision-free route through a world's free space, for driving a robot back to its start.

The trial's policy may end anywhere (at a goal, against a wall, wherever it timed out), and the straight
line back to the spawn often crosses an obstacle (in stage 2 every evaluation goal has a cylinder on its
diagonal to the spawn). :func:`plan_route` searches an 8-connected grid (A*) over the world's bounds for
the shortest path whose every cell keeps ``clearance`` from the world's walls and obstacles
(:meth:`domain.world.World.clearance`), then straightens it: each waypoint is the farthest grid point the
robot can reach in a straight line that keeps the clearance everywhere along it.

The start may lie closer to an obstacle than ``clearance`` (a trial that ended touching one): the route
may then pass through such cells, at a cost that grows with how much clearance they lack, so it leads
away from the obstacle first; cells closer than ``min_clearance`` (the footprint) are never entered.
"""

from __future__ import annotations

import heapq
import math

import numpy as np

from domain.robot import FOOTPRINT_RADIUS
from domain.world import World

ROUTE_CLEARANCE = 0.25  # m from the robot centre to any obstacle surface: footprint 0.105 + margin for control error
CELL = 0.05  # m grid spacing
SEGMENT_STEP = 0.02  # m between checked points along a straightened segment


class NoRoute(ValueError):
    """No route keeps the clearance between the two points."""


def _grid(world: World, cell: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    b = world.bounds
    xs = np.arange(b.xmin + cell / 2, b.xmax, cell)
    ys = np.arange(b.ymin + cell / 2, b.ymax, cell)
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    clear = world.obstacles.clearance(np.column_stack([gx.ravel(), gy.ravel()])).reshape(gx.shape)
    return xs, ys, clear


def leg_is_clear(world: World, a: tuple[float, float], b: tuple[float, float], clearance: float) -> bool:
    """Every point of the straight leg from ``a`` to ``b`` keeps ``clearance``; from an ``a`` closer than that,
    the leg must lead away: a point ``s`` metres along it keeps at least ``a``'s clearance plus ``s / 2``."""
    length = math.hypot(b[0] - a[0], b[1] - a[1])
    n = max(2, int(math.ceil(length / SEGMENT_STEP)) + 1)
    points = np.linspace(a, b, n)
    need = np.minimum(clearance, world.clearance(*a) - 1e-3 + 0.5 * np.linspace(0.0, length, n))
    return bool((world.obstacles.clearance(points) >= need).all())


def plan_route(world: World, start: tuple[float, float], goal: tuple[float, float], *,
               clearance: float = ROUTE_CLEARANCE, min_clearance: float = FOOTPRINT_RADIUS,
               cell: float = CELL) -> list[tuple[float, float]]:
    """Waypoints from ``start`` (excluded) to ``goal`` (the last one), each straight leg keeping ``clearance``
    (or, leaving a start closer than that, not getting closer to the obstacle than ``min_clearance``).
    Raises :class:`NoRoute` when the goal is not reachable so."""
    if leg_is_clear(world, start, goal, clearance):
        return [goal]  # the straight line is clear
    if world.clearance(*goal) < clearance:
        raise NoRoute(f"the goal ({goal[0]:.2f}, {goal[1]:.2f}) is closer than {clearance} m to an obstacle")
    xs, ys, clear = _grid(world, cell)
    nx, ny = clear.shape

    s, g = _nearest(xs, ys, start), _nearest(xs, ys, goal)
    passable = clear >= min_clearance
    passable[s] = True
    penalty = np.where(clear >= clearance, 0.0, 20.0 * (clearance - np.minimum(clear, clearance)) / cell)
    came: dict[tuple[int, int], tuple[int, int]] = {}
    cost = {s: 0.0}
    frontier = [(0.0, s)]
    moves = [(dx, dy, math.hypot(dx, dy)) for dx in (-1, 0, 1) for dy in (-1, 0, 1) if dx or dy]
    while frontier:
        _, here = heapq.heappop(frontier)
        if here == g:
            break
        for dx, dy, step in moves:
            there = (here[0] + dx, here[1] + dy)
            if not (0 <= there[0] < nx and 0 <= there[1] < ny) or not passable[there]:
                continue
            new = cost[here] + step * (1.0 + penalty[there])
            if new < cost.get(there, math.inf):
                cost[there], came[there] = new, here
                heapq.heappush(frontier, (new + math.hypot(g[0] - there[0], g[1] - there[1]), there))
    if g not in cost:
        raise NoRoute(f"no route from ({start[0]:.2f}, {start[1]:.2f}) to ({goal[0]:.2f}, {goal[1]:.2f}) keeps "
                      f"{min_clearance} m from the obstacles")
    cells = [g]
    while cells[-1] != s:
        cells.append(came[cells[-1]])
    points = [start] + [(float(xs[i]), float(ys[j])) for i, j in reversed(cells[:-1])] + [goal]
    return _straightened(world, points, clearance)


def _nearest(xs: np.ndarray, ys: np.ndarray, p: tuple[float, float]) -> tuple[int, int]:
    return int(np.abs(xs - p[0]).argmin()), int(np.abs(ys - p[1]).argmin())


def _straightened(world: World, points: list[tuple[float, float]], clearance: float) -> list[tuple[float, float]]:
    """From each waypoint, jump to the farthest later point a clear straight leg reaches (:func:`leg_is_clear`)."""
    out, i = [], 0
    while i < len(points) - 1:
        j = len(points) - 1
        while j > i + 1 and not leg_is_clear(world, points[i], points[j], clearance):
            j -= 1
        out.append(points[j])
        i = j
    return out
