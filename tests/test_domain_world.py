"""World files: malformed ones fail loudly naming file and field; the shipped ones are sound."""

from __future__ import annotations

import math

import numpy as np
import pytest
import yaml
from scipy import ndimage

from domain.world import WORLDS_DIR, WorldError, load_world, shipped_worlds

SHIPPED = ["stage1", "stage2", "stage3", "stage4"]


def write_world(tmp_path, **changes):
    data = yaml.safe_load((WORLDS_DIR / "stage2.yaml").read_text())
    for path, value in changes.items():
        *parents, leaf = path.split("__")
        node = data
        for key in parents:
            node = node[int(key)] if key.isdigit() else node[key]
        if value is None:
            del node[int(leaf) if leaf.isdigit() else leaf]
        else:
            node[int(leaf) if leaf.isdigit() else leaf] = value
    path = tmp_path / "arena.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


@pytest.mark.parametrize(
    "change, field",
    [
        ({"walls__0__yaw_deg": "ninety"}, "walls.0.yaw_deg"),
        ({"cylinders__1__radius": -0.1}, "cylinders.1.radius"),
        ({"bounds": None}, "bounds"),
        ({"bounds__xmin": 5.0}, "bounds"),
        ({"spawn__x": float("nan")}, "spawn.x"),
        ({"evaluation_goals__2": [1.0, 2.0, 3.0]}, "evaluation_goals.2"),
        ({"training_goals__ymax": -2.0}, "training_goals"),
        ({"colour": "red"}, "colour"),
    ],
)
def test_bad_field_names_file_and_field(tmp_path, change, field):
    path = write_world(tmp_path, **change)
    with pytest.raises(WorldError) as err:
        load_world(path)
    assert str(path) in str(err.value) and f"'{field}'" in str(err.value)


def test_spawn_or_goal_in_an_obstacle_is_rejected(tmp_path):
    with pytest.raises(WorldError, match=r"arena\.yaml: field 'spawn': \(0\.6, 0\.6\) is -0\.150 m"):
        load_world(write_world(tmp_path, spawn__x=0.6, spawn__y=0.6))
    with pytest.raises(WorldError, match="field 'evaluation_goals.1'.*0.100 m from the nearest obstacle"):
        load_world(write_world(tmp_path, evaluation_goals__1=[0.85, 0.6]))
    with pytest.raises(WorldError, match="field 'evaluation_goals.0'.*outside the bounds"):
        load_world(write_world(tmp_path, evaluation_goals__0=[3.0, 0.0]))


def test_unreadable_files(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("walls: [unclosed")
    with pytest.raises(WorldError, match="bad.yaml: not valid YAML"):
        load_world(bad)
    bad.write_text("- just\n- a list\n")
    with pytest.raises(WorldError, match="expected a mapping"):
        load_world(bad)
    with pytest.raises(WorldError, match="no such world"):
        load_world(tmp_path / "missing.yaml")


def test_geometry_arrays_are_read_only_edges_four_per_box():
    w = load_world("stage3")
    assert w.segments.shape == (4 * len(w.walls), 4) and w.circles.shape == (0, 3)
    with pytest.raises(ValueError):
        w.segments[0, 0] = 1.0
    first = w.walls[0].corners()
    np.testing.assert_allclose(w.segments[:4, :2], first)  # edges start at the box's corners, in order
    area = 0.5 * np.sum(first[:, 0] * np.roll(first[:, 1], -1) - np.roll(first[:, 0], -1) * first[:, 1])
    assert area > 0  # counter-clockwise


def test_all_worlds_are_shipped():
    assert set(SHIPPED) <= set(shipped_worlds())


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_goals_are_free_reachable_and_far(name):
    """Spawn and evaluation goals keep the goal clearance (load checks it), and every goal is reachable
    from the spawn for a robot that needs the released code's 0.18 m collision margin."""
    w = load_world(name)
    need = w.training_goals.clearance
    assert w.clearance(w.spawn.x, w.spawn.y) >= need
    assert all(w.clearance(*g) >= need for g in w.evaluation_goals)
    b, step = w.bounds, 0.02
    xs, ys = np.arange(b.xmin, b.xmax + step / 2, step), np.arange(b.ymin, b.ymax + step / 2, step)
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    free = w.obstacles.clearance(np.c_[gx.ravel(), gy.ravel()]).reshape(gx.shape) > 0.18
    regions, _ = ndimage.label(free)

    def cell(x, y):
        return regions[round((x - b.xmin) / step), round((y - b.ymin) / step)]

    home = cell(w.spawn.x, w.spawn.y)
    assert home != 0
    for goal in w.evaluation_goals:
        assert cell(*goal) == home, f"{name}: goal {goal} is not reachable from the spawn"
        assert math.dist(goal, (w.spawn.x, w.spawn.y)) > 1.5
