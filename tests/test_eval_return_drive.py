"""The service's side of the drive back to the start (evaluation.return_drive): arrival within the start
tolerances, the guards that stop it and ask the operator, and the flags that set it up."""

from __future__ import annotations

import math

import pytest

from arena.cli import build_parser
from domain.world import load_world, parse_world
from evaluation.return_drive import ReturnTrip, not_at_start
from evaluation.runner_config import RunnerConfig
from evaluation.runner_options import runner_config

STAGE2 = load_world("stage2")
FLOOR = parse_world({"name": "floor", "bounds": {"xmin": -1.85, "xmax": 1.85, "ymin": -1.85, "ymax": 1.85},
                     "spawn": {"x": 0, "y": 0, "yaw": 0}, "evaluation_goals": [[1.5, 1.5]],
                     "training_goals": {"xmin": -1.65, "xmax": 1.65, "ymin": -1.65, "ymax": 1.65}})  # taped, no walls
CONFIG = RunnerConfig(sim=True, teleport=False)


def test_a_trial_starts_only_within_both_tolerances():
    assert not_at_start(0.07, -0.07, math.radians(14), STAGE2, CONFIG, "it") is None
    assert "0.113 m" in not_at_start(0.08, 0.08, 0.0, STAGE2, CONFIG, "it")
    assert "20 deg" in not_at_start(0.0, 0.0, math.radians(-20), STAGE2, CONFIG, "it")


def test_the_request_names_the_start_the_route_and_the_tolerances():
    trip = ReturnTrip(STAGE2, CONFIG, (-1.5, 1.5, 0.0, 10.0))
    request = trip.request()
    assert request["command"] == "return" and request["pose"] == [0.0, 0.0, 0.0]
    assert request["path"][-1] == [0.0, 0.0] and len(request["path"]) >= 2, "round the cylinder"
    assert request["tolerance"] == [0.10, pytest.approx(math.radians(15))] and request["controller"] == "path"


def test_arrival_is_half_a_second_standing_within_the_tolerances():
    trip = ReturnTrip(STAGE2, CONFIG, (0.5, 0.0, 0.0, 10.0))
    trip.on_pose(0.05, 0.0, 0.1, 20.0)
    trip.on_pose(0.045, 0.0, 0.1, 20.3)
    assert not trip.finished
    trip.on_pose(0.2, 0.0, 0.1, 20.4)  # out again: the half second starts over
    for k, yaw in enumerate((0.25, 0.2, 0.15, 0.1)):  # within the tolerances, but still turning
        trip.on_pose(0.03, 0.0, yaw, 20.5 + 0.2 * k)
    assert not trip.finished
    trip.on_pose(0.03, 0.0, 0.1, 21.2)
    trip.on_pose(0.032, 0.0, 0.1, 21.6)
    assert trip.state == "arrived" and trip.record()["time"] == pytest.approx(11.6)


@pytest.mark.parametrize("pose, why", [
    ((0.6 - 0.15 - 0.09, 0.6, 0.0, 12.0), "of an obstacle"),  # footprint touching the cylinder
    ((0.3, 0.0, 0.0, 71.0), "not back after 61 s"),
])
def test_the_guards_stop_the_drive(pose, why):
    trip = ReturnTrip(STAGE2, CONFIG, (1.0, 0.0, 0.0, 10.0))
    trip.on_pose(*pose)
    assert trip.state == "stopped" and why in trip.why


def test_leaving_the_margin_inside_the_arena_stops_the_drive():
    trip = ReturnTrip(FLOOR, CONFIG, (1.0, 0.0, 0.0, 10.0))
    trip.on_pose(1.74, 0.0, 0.0, 12.0)
    assert not trip.finished
    trip.on_pose(1.80, 0.0, 0.0, 12.5)  # 0.05 m from the edge of a taped arena; the margin is 0.1 m
    assert trip.state == "stopped" and "margin" in trip.why


def test_a_drive_beginning_near_the_edge_may_stay_there_but_not_go_farther():
    trip = ReturnTrip(FLOOR, CONFIG, (1.79, 0.0, 0.0, 10.0))  # a trial that ended 0.06 m from the edge
    trip.on_pose(1.80, 0.0, 0.0, 10.5)
    assert not trip.finished
    trip.on_pose(1.82, 0.0, 0.0, 11.0)
    assert trip.state == "stopped" and "margin" in trip.why


def test_an_unseen_robot_holds_first_and_stops_the_drive_after_the_pause_limit():
    trip = ReturnTrip(STAGE2, CONFIG, (1.0, 0.0, 0.0, 10.0))
    trip.on_unseen(4.9, lost=True)
    assert not trip.finished
    trip.on_unseen(5.1, lost=True)
    assert trip.state == "stopped" and "tracker lost" in trip.why


def _config(*flags: str) -> RunnerConfig:
    return runner_config(build_parser().parse_args(["serve", *flags]))


def test_the_flags_set_the_return_up():
    config = _config("--sim", "--no-teleport", "--start-pose-tolerance", "0.08", "10", "--return-timeout", "45",
                     "--return-margin", "0.05", "--return-controller", "policy", "--pause-limit", "3")
    assert config.drives_back and not config.teleports
    assert config.start_position_tolerance == 0.08 and config.start_heading_tolerance == pytest.approx(math.radians(10))
    assert (config.return_timeout, config.return_margin, config.return_controller, config.pause_limit) == (
        45.0, 0.05, "policy", 3.0)
    assert _config("--sim").teleports and not _config("--sim").drives_back
    assert _config("--return-to-start").drives_back
    with pytest.raises(ValueError, match="--no-teleport needs --sim"):
        _config("--no-teleport")
