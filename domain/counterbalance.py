"""Which model drives each planned trial of a session that compares several models in one sitting.

Running every DQN trial before every DDQN trial lets whatever drifts during a session (the battery, the
light, the floor, the operator) pass for a difference between the algorithms. A counterbalanced order
spreads the models over the session so that drift cancels:

- ``abba``: within each goal the repetitions run in mirrored blocks (A B | B A | A B ..., for three
  models A B C | C B A | ...), and each goal starts one model further on (goal 0 A B B A, goal 1 B A A B).
  Each model drives each goal equally often; when ``trials_per_goal`` is a multiple of twice the number
  of models, each model's mean repetition index per goal is the same, so a linear drift cancels; and with
  the goals a multiple of the models, each round (every goal once) has every model equally often.
- ``random``: each goal's repetitions are a seeded random permutation of a balanced multiset (each model
  ``trials_per_goal / models`` times), reproducible from the seed.

The result is an assignment ``[goal][repetition] -> model index``; the service stores it with the session,
so a session's order never depends on this module's (or numpy's) later behaviour. Pure: numpy only.
"""

from __future__ import annotations

import numpy as np

ORDERS = ("abba", "random")
MAX_SEED = 2**31 - 1


def abba(n_goals: int, trials_per_goal: int, n_models: int) -> list[list[int]]:
    """Mirrored blocks of the models per goal, each goal's blocks rotated by one model."""
    rows = []
    for goal in range(n_goals):
        row = []
        for rep in range(trials_per_goal):
            block, pos = divmod(rep, n_models)
            k = pos if block % 2 == 0 else n_models - 1 - pos
            row.append((k + goal) % n_models)
        rows.append(row)
    return rows


def seeded_random(n_goals: int, trials_per_goal: int, n_models: int, seed: int) -> list[list[int]]:
    """Per goal, a random order of each model ``trials_per_goal / n_models`` times (numpy's PCG64 from
    ``seed``)."""
    rng = np.random.default_rng(seed)
    balanced = np.repeat(np.arange(n_models), trials_per_goal // n_models)
    return [[int(m) for m in rng.permutation(balanced)] for _ in range(n_goals)]


def assignment(order: str, n_goals: int, trials_per_goal: int, n_models: int, seed: int | None = None) -> list[list[int]]:
    """The model index of every (goal, repetition) for ``order``; ValueError (with the reason) for an order
    that cannot be balanced or is unknown, or a random order without a seed."""
    if order not in ORDERS:
        raise ValueError(f"unknown order {order!r}; expected one of {', '.join(ORDERS)}")
    if n_models < 1 or n_goals < 1 or trials_per_goal < 1:
        raise ValueError("need at least one goal, one trial per goal and one model")
    if trials_per_goal % n_models:
        raise ValueError(f"trials_per_goal ({trials_per_goal}) must be a multiple of the number of models "
                         f"({n_models}), so that each model drives each goal equally often")
    if order == "abba":
        return abba(n_goals, trials_per_goal, n_models)
    if seed is None or not 0 <= seed <= MAX_SEED:
        raise ValueError(f"a random order needs a seed in 0..{MAX_SEED}, got {seed}")
    return seeded_random(n_goals, trials_per_goal, n_models, seed)
