"""The collision benchmark (`bench/collisions.py`) on a small budget: simulated trials, crashes included,
replayed through the runner's TrialWatch with the realistic LDS-01 and a noisy tracked pose."""

from __future__ import annotations

import sys

import pytest
from helpers import REPO, shipped_model

if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

from bench.collisions import MODELS, default_worlds, run  # noqa: E402


@pytest.fixture(scope="module")
def summary():
    for name in MODELS.split(","):
        shipped_model(name)
    return run(default_worlds(held_out=1), trials_per_world=8, epsilon=0.3, seed=0, noise=0.002)


def test_every_simulated_collision_is_judged_a_collision(summary):
    crashes = summary.of("collision")
    assert len(summary.judged) == 40 and len(crashes) >= 5
    assert summary.missed_collisions == [], [(j.sim.world.name, j.reason) for j in summary.missed_collisions]
    assert {j.reason for j in crashes} <= {"footprint", "stall", "out_of_bounds"}
    assert not any(j.scan_rule_alone for j in crashes), "LDS-01 scans read 0.0 under 0.12 m: the scan rule is blind"


def test_no_simulated_success_is_judged_a_collision(summary):
    successes = summary.of("success")
    assert len(successes) >= 5
    assert summary.false_collisions == [], [(j.sim.world.name, j.reason) for j in summary.false_collisions]
    assert all(j.reason == "goal_reached" for j in successes)
