"""Counterbalanced model orders (domain.counterbalance): every model drives every goal equally often, ABBA's
mirrored blocks cancel a linear drift, and a seeded random order is reproducible."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from domain.counterbalance import abba, assignment


def counts(row: list[int], n_models: int) -> list[int]:
    return [row.count(m) for m in range(n_models)]


def test_abba_is_abba_and_each_goal_starts_one_model_on():
    assert abba(4, 4, 2) == [[0, 1, 1, 0], [1, 0, 0, 1], [0, 1, 1, 0], [1, 0, 0, 1]]
    assert abba(1, 6, 3) == [[0, 1, 2, 2, 1, 0]]


@pytest.mark.parametrize("n_goals, trials, n_models", [(4, 4, 2), (4, 8, 2), (3, 6, 3), (6, 12, 3), (5, 8, 4)])
def test_abba_balances_models_per_goal_positions_and_rounds(n_goals, trials, n_models):
    table = abba(n_goals, trials, n_models)
    assert len(table) == n_goals and all(len(row) == trials for row in table)
    for row in table:
        assert counts(row, n_models) == [trials // n_models] * n_models
        # trials a multiple of 2 x models: the mirrored blocks give every model the same mean position
        means = [np.mean([r for r, m in enumerate(row) if m == k]) for k in range(n_models)]
        assert means == pytest.approx([means[0]] * n_models)
    if n_goals % n_models == 0:  # each round (every goal once) has every model equally often
        for rep in range(trials):
            assert counts([row[rep] for row in table], n_models) == [n_goals // n_models] * n_models
    # over the whole session in run order (round by round) every model's mean run position is the same
    order = [table[g][r] for r in range(trials) for g in range(n_goals)]
    if n_goals % n_models == 0:
        means = [np.mean([i for i, m in enumerate(order) if m == k]) for k in range(n_models)]
        assert means == pytest.approx([means[0]] * n_models)


def test_seeded_random_is_reproducible_balanced_and_depends_on_the_seed():
    first = assignment("random", 4, 8, 2, seed=7)
    assert first == assignment("random", 4, 8, 2, seed=7)
    assert all(counts(row, 2) == [4, 4] for row in first)
    others = [assignment("random", 4, 8, 2, seed=s) for s in range(1, 6)]
    assert any(o != first for o in others)
    # not ABBA in disguise: across seeds the goals' orders vary
    assert len({tuple(row) for o in others for row in o}) > 4
    three = assignment("random", 2, 9, 3, seed=0)
    assert all(counts(row, 3) == [3, 3, 3] for row in three)


def test_random_orders_cover_the_balanced_permutations():
    seen = {tuple(row) for seed in range(200) for row in assignment("random", 1, 4, 2, seed=seed)}
    assert seen == set(itertools.permutations([0, 0, 1, 1]))


@pytest.mark.parametrize("args, message", [
    (("abba", 4, 3, 2), "multiple of the number of models"),
    (("random", 4, 5, 2, 1), "multiple of the number of models"),
    (("random", 4, 4, 2, None), "needs a seed"),
    (("random", 4, 4, 2, -1), "needs a seed"),
    (("latin", 4, 4, 2), "unknown order"),
    (("abba", 0, 4, 2), "at least one goal"),
])
def test_unbalanceable_or_unknown_orders_are_refused(args, message):
    with pytest.raises(ValueError, match=message):
        assignment(*args)


def test_one_model_drives_everything():
    assert assignment("abba", 2, 3, 1) == [[0, 0, 0], [0, 0, 0]]
