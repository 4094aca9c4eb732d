"""How many trials a DQN-vs-DDQN comparison needs: the exact power of the two-sided Fisher test.

The paper compares success counts out of 4 trials per algorithm and world. Whether that can tell two success
rates apart is a power question, answered here exactly, not with a normal approximation (which is useless at
these sizes): for ``n`` trials per algorithm, enumerate every outcome ``(x1, x2)``, decide it with the same
two-sided Fisher exact test ``scipy.stats.fisher_exact`` runs (conditional on the total successes, the
p-value sums the hypergeometric probabilities no larger than the observed one, with the same relative
tolerance scipy uses), and add up the binomial probabilities of the outcomes it rejects.

Exact power is not monotonic in ``n`` (the test is discrete, so it saw-tooths); :func:`trials_needed` gives
the smallest ``n`` that reaches the power, and how far past it every ``n`` does too.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# scipy.stats.fisher_exact counts tables with probability <= the observed one times (1 + 1e-7) as "as extreme".
_RELATIVE_TOLERANCE = 1 + 1e-7


def rejection_region(n1: int, n2: int, alpha: float = 0.05) -> np.ndarray:
    """A boolean ``(n1 + 1, n2 + 1)`` array: True where ``x1`` successes of ``n1`` against ``x2`` of ``n2`` give
    a two-sided Fisher p-value ``<= alpha``."""
    from scipy.special import gammaln

    _check_sizes(n1, n2)
    x1, x2 = np.arange(n1 + 1)[:, None], np.arange(n2 + 1)[None, :]

    def log_choose(n, k):
        return gammaln(n + 1) - gammaln(k + 1) - gammaln(n - k + 1)

    # the hypergeometric probability of every table given its margins (its total successes x1 + x2)
    table = np.exp(log_choose(n1, x1) + log_choose(n2, x2) - log_choose(n1 + n2, x1 + x2))
    reject = np.zeros((n1 + 1, n2 + 1), dtype=bool)
    for total in range(n1 + n2 + 1):
        a = np.arange(max(0, total - n2), min(n1, total) + 1)
        pmf = table[a, total - a]
        # p-value of each table: the mass of all tables with the same margins that are at most as likely
        order = np.sort(pmf)
        p = np.cumsum(order)[np.searchsorted(order, pmf * _RELATIVE_TOLERANCE, side="right") - 1]
        reject[a, total - a] = np.minimum(p, 1.0) <= alpha
    return reject


def fisher_power(p1: float, p2: float, n1: int, n2: int | None = None, alpha: float = 0.05) -> float:
    """The probability that a two-sided Fisher test at level ``alpha`` rejects "equal success rates" when the
    true rates are ``p1`` and ``p2`` with ``n1`` and ``n2`` (default ``n1``) trials."""
    n2 = n1 if n2 is None else n2
    _check_rates(p1, p2)
    reject = rejection_region(n1, n2, alpha)
    outcome = np.outer(_binomial(n1, p1), _binomial(n2, p2))
    return float(min(1.0, outcome[reject].sum()))


@dataclass(frozen=True)
class TrialsNeeded:
    """The answer of :func:`trials_needed`: ``n`` trials per algorithm (None: not within the search limit)."""

    n: int | None
    power: float | None  # the exact power at n
    stays_to: int | None  # every n' in [n, stays_to] reaches the power too (checked up to n + MARGIN)


MARGIN = 20  # trials past the first n checked for the saw-tooth dropping back below the power
PAPER_TRIALS = 4  # the paper's trials per pre-trained model and environment


def trials_needed(p1: float, p2: float, alpha: float = 0.05, power: float = 0.8, limit: int = 500) -> TrialsNeeded:
    """The fewest trials per algorithm (equal for both) at which the two-sided Fisher test reaches ``power``."""
    _check_rates(p1, p2)
    if not 0 < power < 1:
        raise ValueError(f"power must lie in (0, 1), got {power}")
    if not 0 < alpha < 1:
        raise ValueError(f"alpha must lie in (0, 1), got {alpha}")
    if p1 == p2:
        return TrialsNeeded(None, None, None)  # no n tells equal rates apart
    first = first_power = None
    for n in range(1, limit + 1):
        achieved = fisher_power(p1, p2, n, alpha=alpha)
        if first is None:
            if achieved >= power:
                first, first_power = n, achieved
        elif achieved < power:
            return TrialsNeeded(first, first_power, n - 1)
        if first is not None and n == first + MARGIN:
            break
    return TrialsNeeded(first, first_power, None if first is None else min(limit, first + MARGIN))


def plan(p1: float, p2: float, alpha: float = 0.05, power: float = 0.8, limit: int = 500) -> dict:
    """The answer to "how many trials do I need" as ``arena study plan --json`` prints it and
    ``/api/stats/plan`` returns it: the trials per algorithm, the power they give, how far past them the power
    holds, and the power the paper's 4 trials per algorithm had."""
    if limit < 1:
        raise ValueError(f"the search limit must be at least 1 trial, got {limit}")
    needed = trials_needed(p1, p2, alpha=alpha, power=power, limit=limit)
    return {
        "p1": p1, "p2": p2, "alpha": alpha, "power": power, "test": "two-sided Fisher exact test, computed exactly",
        "trials_per_algorithm": needed.n, "power_at_trials": needed.power, "power_holds_up_to": needed.stays_to,
        "paper_trials": PAPER_TRIALS, "paper_power": fisher_power(p1, p2, PAPER_TRIALS, alpha=alpha),
    }


def _binomial(n: int, p: float) -> np.ndarray:
    """P(k successes of n) for k = 0..n, in log space (scipy's binom.pmf overflows for p near 1e-308)."""
    from scipy.special import gammaln, xlog1py, xlogy

    k = np.arange(n + 1)
    return np.exp(gammaln(n + 1) - gammaln(k + 1) - gammaln(n - k + 1) + xlogy(k, p) + xlog1py(n - k, -p))


def _check_sizes(n1: int, n2: int) -> None:
    if n1 < 1 or n2 < 1:
        raise ValueError(f"trials per algorithm must be at least 1, got {n1} and {n2}")


def _check_rates(p1: float, p2: float) -> None:
    for name, p in (("p1", p1), ("p2", p2)):
        if not 0.0 <= p <= 1.0:
            raise ValueError(f"{name} must be a success rate in [0, 1], got {p}")
