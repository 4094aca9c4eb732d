"""Generated arenas: the rules they promise, the committed held-out set, and training across them."""

from __future__ import annotations

import re
from collections import deque

import numpy as np
import pytest

from domain.task import TaskConfig
from domain.world import load_world
from sim import procgen
from sim.arena_rotation import RotatingArenas
from sim.kinematics import ROBOT_RADIUS

HELD_OUT = procgen.held_out_paths()


def reachable(world, start, goal, cell=0.025) -> bool:
    """Breadth-first search on a fine grid of points where the robot disk fits with 5 cm to spare."""
    b = world.bounds
    xs, ys = np.arange(b.xmin + cell / 2, b.xmax, cell), np.arange(b.ymin + cell / 2, b.ymax, cell)
    gx, gy = np.meshgrid(xs, ys)
    free = (world.obstacles.clearance(np.c_[gx.ravel(), gy.ravel()]) >= ROBOT_RADIUS + 0.05).reshape(gx.shape)
    def index(p):
        return int(np.argmin(abs(ys - p[1]))), int(np.argmin(abs(xs - p[0])))
    s, g = index(start), index(goal)
    seen, queue = {s}, deque([s])
    while queue:
        r, c = queue.popleft()
        if (r, c) == g:
            return True
        for dr, dc in ((1, 0), (-1, 0), (0, 1), (0, -1)):
            n = (r + dr, c + dc)
            if 0 <= n[0] < free.shape[0] and 0 <= n[1] < free.shape[1] and free[n] and n not in seen:
                seen.add(n)
                queue.append(n)
    return False


def test_twenty_held_out_worlds_are_committed_and_reproducible():
    assert len(HELD_OUT) >= 20
    for i, path in enumerate(HELD_OUT):
        committed, again = load_world(path), procgen.held_out_world(i)
        assert committed.name == again.name == f"held-out-{i:02d}"
        assert committed.model_dump(exclude={"source"}) == again.model_dump(exclude={"source"})


@pytest.mark.parametrize("path", HELD_OUT[:20:4], ids=lambda p: p.stem)
def test_a_free_path_joins_the_spawn_to_every_goal(path):
    world = load_world(path)
    for goal in world.evaluation_goals:
        assert reachable(world, (world.spawn.x, world.spawn.y), goal)


def test_generated_arenas_follow_the_rules():
    worlds = [procgen.training_world(7, k) for k in range(40)]
    sides = np.array([[w.bounds.xmax - w.bounds.xmin, w.bounds.ymax - w.bounds.ymin] for w in worlds])
    assert sides.min() >= 3.0 and sides.max() <= 5.0 and not np.allclose(sides[:, 0], sides[:, 1])
    counts = [int(re.search(r"(\d+) obstacles", w.description).group(1)) for w in worlds]
    assert min(counts) >= 0 and max(counts) <= 8 and len(set(counts)) >= 7
    assert sum(c == 0 for c in counts) <= 10  # each obstacle is redrawn, not the whole arena: no pile-up at 0
    assert any(len(w.walls) - 4 + len(w.cylinders) > c for w, c in zip(worlds, counts))  # pockets: 2-3 boxes
    radii = [c.radius for w in worlds for c in w.cylinders]
    assert radii and min(radii) >= 0.08 and max(radii) <= 0.30
    assert any(abs(b.yaw_deg) % 90 > 1 for w in worlds for b in w.walls[4:])  # slanted boxes and walls
    for w in worlds:  # goals near the corners, clear of obstacles, 1 m from the spawn
        corners = [(w.bounds.xmin, w.bounds.ymin), (w.bounds.xmax, w.bounds.ymin),
                   (w.bounds.xmax, w.bounds.ymax), (w.bounds.xmin, w.bounds.ymax)]
        for goal, corner in zip(w.evaluation_goals, corners):
            assert max(abs(goal[0] - corner[0]), abs(goal[1] - corner[1])) <= 0.8 + 1e-9
            assert w.clearance(*goal) >= procgen.GOAL_CLEARANCE
            assert np.hypot(goal[0] - w.spawn.x, goal[1] - w.spawn.y) >= 1.0


def test_training_and_held_out_seeds_never_meet():
    held = {load_world(p).model_dump_json(exclude={"source", "name", "description"}) for p in HELD_OUT}
    for k in range(20):  # the first arenas of the shipped models' training run (seed 1)
        train = procgen.training_world(1, k).model_dump_json(exclude={"source", "name", "description"})
        assert train not in held


def test_world_sets():
    names = [w.name for w in procgen.world_set("held-out")]
    assert names[:20] == [f"held-out-{i:02d}" for i in range(20)] and names[20:] == [f"stage{i}" for i in range(1, 5)]
    assert [w.name for w in procgen.world_set("stage1,stage3")] == ["stage1", "stage3"]


def test_rotation_moves_one_group_to_a_fresh_arena_and_truncates_its_episodes():
    env = RotatingArenas(8, TaskConfig.paper(), seed=3, groups=2, swap_every=5)
    env.reset()
    first = [w.name for w in env.worlds]
    rng = np.random.default_rng(0)
    for step in range(1, 11):
        obs, reward, terminated, truncated, info = env.step(rng.integers(0, 5, 8))
        if step == 5:  # group 1 moved: its running episodes end as truncated, outcome 0
            moved = slice(4, 8)
            assert truncated[moved].all() or (terminated[moved] | truncated[moved]).all()
            assert [w.name for w in env.worlds] == [first[0], "train-3-2"]
    assert [w.name for w in env.worlds] == ["train-3-3", "train-3-2"]
    assert obs.shape == (8, 26) and env.arenas_made == 4
