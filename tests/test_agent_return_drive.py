"""The drive back to the start: the route around the world's obstacles (domain.route) and the agent's
go-to-pose controller (agent.return_drive), driven on the simulator's kinematics."""

from __future__ import annotations

import math

import numpy as np
import pytest

from agent.return_drive import GoToPose, parse_request
from domain.robot import FOOTPRINT_RADIUS
from domain.route import ROUTE_CLEARANCE, NoRoute, leg_is_clear, plan_route
from domain.world import load_world, parse_world
from sim.kinematics import integrate

STAGE2 = load_world("stage2")


def _legs(start, route):
    return list(zip([start, *route[:-1]], route))


def test_in_an_empty_arena_the_route_is_the_straight_line():
    assert plan_route(load_world("stage1"), (-1.5, 1.5), (0.0, 0.0)) == [(0.0, 0.0)]


@pytest.mark.parametrize("goal", STAGE2.evaluation_goals)
def test_in_stage2_the_route_goes_round_the_cylinder_on_the_diagonal(goal):
    start = tuple(goal)
    assert not leg_is_clear(STAGE2, start, (0.0, 0.0), ROUTE_CLEARANCE), "the straight line hits a cylinder"
    route = plan_route(STAGE2, start, (0.0, 0.0))
    assert route[-1] == (0.0, 0.0) and 2 <= len(route) <= 5
    for a, b in _legs(start, route):
        points = np.linspace(a, b, 200)
        assert STAGE2.obstacles.clearance(points).min() >= ROUTE_CLEARANCE - 1e-6


def test_a_start_touching_an_obstacle_leads_away_from_it_first():
    start = (0.6 - 0.15 - 0.11, 0.6)  # 0.11 m from the cylinder at (0.6, 0.6): inside the footprint margin
    route = plan_route(STAGE2, start, (0.0, 0.0))
    first = np.linspace(start, route[0], 50)
    clearance = STAGE2.obstacles.clearance(first)
    assert clearance.min() >= STAGE2.clearance(*start) - 1e-3 and clearance[-1] > clearance[0]


def test_an_unreachable_goal_has_no_route():
    walled = parse_world({
        "name": "walled", "bounds": {"xmin": -2, "xmax": 2, "ymin": -2, "ymax": 2}, "spawn": {"x": -1.5, "y": 0},
        "walls": [{"center": [0.0, 0.0], "size": [0.1, 4.0]}],
        "training_goals": {"xmin": -1.8, "xmax": -0.5, "ymin": -1.8, "ymax": 1.8},
        "evaluation_goals": [[-1.0, 1.0]]})
    with pytest.raises(NoRoute):
        plan_route(walled, (1.5, 0.0), (-1.5, 0.0))


def _drive(go: GoToPose, pose, seconds: float = 90.0, dt: float = 1 / 30, world=None):
    """Ideal kinematics under the controller; returns the final pose and the smallest clearance."""
    pose = np.array([pose], dtype=float)
    nearest = math.inf
    for _ in range(int(seconds / dt)):
        v, w = go.command(*pose[0])
        if go.phase == "done":
            break
        pose = integrate(pose, np.array([v]), np.array([w]), dt)
        if world is not None:
            nearest = min(nearest, world.clearance(*pose[0, :2]))
    return pose[0], nearest


@pytest.mark.parametrize("start", [(1.2, -0.7, 0.0), (-1.5, 1.5, math.pi), (0.3, 0.0, 0.0), (0.02, 0.01, 2.5)])
def test_the_controller_stops_well_inside_the_tolerances(start):
    go = GoToPose(((0.0, 0.0),), 0.0, (0.10, math.radians(15)))
    (x, y, yaw), _ = _drive(go, start)
    assert go.phase == "done"
    assert math.hypot(x, y) <= 0.03 and abs(math.remainder(yaw, math.tau)) <= math.radians(7.5)


def test_the_controller_follows_the_route_clear_of_the_obstacles():
    start = (-1.5, 1.5, -math.pi / 4)  # facing the spawn, i.e. the cylinder
    route = plan_route(STAGE2, start[:2], (0.0, 0.0))
    go = GoToPose(tuple(route), 0.0, (0.10, math.radians(15)))
    (x, y, _), nearest = _drive(go, start, world=STAGE2)
    assert go.phase == "done" and math.hypot(x, y) <= 0.03
    assert nearest >= ROUTE_CLEARANCE - 0.05 > FOOTPRINT_RADIUS


def test_once_there_only_leaving_the_tolerance_makes_it_drive_again():
    go = GoToPose(((0.0, 0.0),), 0.0, (0.10, math.radians(15)))
    _drive(go, (0.5, 0.0, math.pi))
    assert go.command(0.07, 0.0, math.radians(12)) == (0.0, 0.0), "noise inside the tolerance must not move it"
    v, w = go.command(0.0, 0.0, math.radians(20))
    assert v == 0.0 and w < 0, "turned out of the tolerance: it turns back on the spot"


BOUNDS = STAGE2.bounds


@pytest.mark.parametrize("command, why", [
    ({"command": "return"}, "needs pose"),
    ({"command": "return", "pose": [0, 0, 0], "tolerance": [0.1, float("nan")]}, "finite"),
    ({"command": "return", "pose": [0, 0, 0], "tolerance": [5.0, 0.2]}, "outside"),
    ({"command": "return", "pose": [0, 0, 0], "tolerance": [0.1, 0.2], "path": [[9.0, 0.0]]}, "outside the bounds"),
    ({"command": "return", "pose": [0, 0, 0], "tolerance": [0.1, 0.2], "path": [[0, 0]] * 201}, "waypoints"),
    ({"command": "return", "pose": [0, 0, 0], "tolerance": [0.1, 0.2], "controller": "teleport"}, "controller"),
])
def test_a_malformed_return_is_refused_with_a_reason(command, why):
    with pytest.raises(ValueError, match=why):
        parse_request(command, BOUNDS)


def test_a_return_ends_at_the_start_point():
    request = parse_request({"command": "return", "pose": [0.0, 0.0, 0.5], "tolerance": [0.1, 0.26],
                             "path": [[-0.9, 0.3]]}, BOUNDS)
    assert request.path == ((-0.9, 0.3), (0.0, 0.0)) and request.controller == "path"
