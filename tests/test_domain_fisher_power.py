"""The exact power of the two-sided Fisher test, checked against scipy's own test and a simulation."""

import json
import subprocess

import numpy as np
import pytest
from helpers import PYTHON, REPO
from scipy.stats import fisher_exact

from domain.fisher_power import fisher_power, rejection_region, trials_needed


@pytest.mark.parametrize("n1,n2", [(4, 4), (9, 5), (30, 30), (12, 40)])
def test_rejection_region_is_scipys_fisher_test(n1, n2):
    region = rejection_region(n1, n2, alpha=0.05)
    scipy_region = np.array([[fisher_exact([[a, n1 - a], [b, n2 - b]])[1] <= 0.05 for b in range(n2 + 1)]
                             for a in range(n1 + 1)])
    assert (region == scipy_region).all()


def test_power_matches_a_simulation_of_the_test():
    rng = np.random.default_rng(3)
    n, p1, p2, runs = 20, 0.9, 0.55, 4000
    x1, x2 = rng.binomial(n, p1, runs), rng.binomial(n, p2, runs)
    simulated = np.mean([fisher_exact([[a, n - a], [b, n - b]])[1] <= 0.05 for a, b in zip(x1, x2)])
    exact = fisher_power(p1, p2, n)
    assert abs(simulated - exact) < 3 * np.sqrt(exact * (1 - exact) / runs)
    assert 0.5 < exact < 0.8  # a case where the answer is neither trivial nor certain


def test_the_papers_four_trials_and_the_trials_a_fifty_point_gap_needs():
    # 4/4 vs x/4: only 0/4 gives p <= 0.05 (p = 0.029), so with p2 = 0.5 the power is P(x = 0) = 1/16
    assert fisher_power(1.0, 0.5, 4) == pytest.approx(1 / 16)
    needed = trials_needed(1.0, 0.5)
    assert needed.n == 12 and needed.power >= 0.8
    assert fisher_power(1.0, 0.5, 11) < 0.8  # and no fewer would do
    assert all(fisher_power(1.0, 0.5, n) >= 0.8 for n in range(12, needed.stays_to + 1))


def test_extreme_rates_neither_overflow_nor_lose_mass():
    # schemathesis found p2 = 1.1e-308 overflowing scipy's binomial; the exact power must still be a probability
    assert 0.0 <= fisher_power(0.0, 1.1125369292536007e-308, 4) <= 1.0
    assert fisher_power(1.0, 0.0, 4) == pytest.approx(1.0)  # 4/4 vs 0/4 always, and Fisher rejects it


def test_the_test_keeps_its_level_and_equal_rates_need_no_plan():
    for p in (0.3, 0.5, 0.9):
        assert fisher_power(p, p, 25) <= 0.05  # Fisher's test is conservative
    assert trials_needed(0.7, 0.7).n is None
    with pytest.raises(ValueError, match="p2 must be a success rate"):
        fisher_power(0.5, 1.5, 4)


def test_arena_study_plan_prints_the_answer():
    out = subprocess.run([PYTHON, "-m", "arena.cli", "study", "plan", "--p1", "1.0", "--p2", "0.5", "--json"],
                         cwd=REPO, capture_output=True, text=True, timeout=60, check=True).stdout
    answer = json.loads(out)
    assert answer["trials_per_algorithm"] == 12 and answer["paper_power"] == pytest.approx(0.0625)
    bad = subprocess.run([PYTHON, "-m", "arena.cli", "study", "plan", "--p1", "2", "--p2", "0.5"],
                         cwd=REPO, capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and "p1 must be a success rate in [0, 1], got 2.0" in bad.stderr
