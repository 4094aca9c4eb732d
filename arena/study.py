"""``arena study``: the paper's DQN-vs-DDQN question asked with enough trials to answer it.

``arena study plan`` answers "how many trials do I need" before any robot moves: the trials per algorithm
at which a two-sided exact Fisher test tells two success rates apart with the wanted power, and the power
the paper's own 4 trials per algorithm and world had (:mod:`domain.fisher_power`).
"""

from __future__ import annotations

import argparse
import json

from domain.fisher_power import MARGIN, fisher_power, trials_needed

PAPER_TRIALS = 4  # the paper's trials per pre-trained model and environment


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("study", help="the DQN-vs-DDQN question: how many trials it needs (study plan)",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    study = p.add_subparsers(dest="study_command", metavar="SUBCOMMAND", required=True)
    plan = study.add_parser("plan", help="trials per algorithm an exact Fisher test needs to tell two rates apart",
                            description=_plan.__doc__)
    plan.add_argument("--p1", type=float, required=True, help="one algorithm's expected success rate, e.g. 1.0")
    plan.add_argument("--p2", type=float, required=True, help="the other's, e.g. 0.5")
    plan.add_argument("--alpha", type=float, default=0.05, help="two-sided significance level (default 0.05)")
    plan.add_argument("--power", type=float, default=0.8, help="wanted power (default 0.8)")
    plan.add_argument("--max-trials", type=int, default=500, help="search limit, trials per algorithm (default 500)")
    plan.add_argument("--json", action="store_true", help="print the answer as JSON")
    plan.set_defaults(func=_plan)


def plan_answer(p1: float, p2: float, alpha: float = 0.05, power: float = 0.8, limit: int = 500) -> dict:
    """The plan as the JSON ``arena study plan --json`` prints and the dashboard shows."""
    if limit < 1:
        raise ValueError(f"--max-trials must be at least 1, got {limit}")
    needed = trials_needed(p1, p2, alpha=alpha, power=power, limit=limit)
    return {
        "p1": p1, "p2": p2, "alpha": alpha, "power": power, "test": "two-sided Fisher exact test, computed exactly",
        "trials_per_algorithm": needed.n, "power_at_trials": needed.power, "power_holds_up_to": needed.stays_to,
        "paper_trials": PAPER_TRIALS, "paper_power": fisher_power(p1, p2, PAPER_TRIALS, alpha=alpha),
    }


def _plan(args: argparse.Namespace) -> int:
    """The trials per algorithm that a two-sided exact Fisher test needs to tell success rates P1 and P2 apart
    with the given power, and the power that the paper's 4 trials per algorithm and world had."""
    answer = plan_answer(args.p1, args.p2, args.alpha, args.power, args.max_trials)
    if args.json:
        print(json.dumps(answer, indent=2))
        return 0
    rates = f"{100 * args.p1:g} % vs {100 * args.p2:g} %"
    n = answer["trials_per_algorithm"]
    if n is None:
        reason = "equal rates cannot be told apart" if args.p1 == args.p2 else f"not within {args.max_trials} trials"
        print(f"{rates}: no number of trials reaches power {args.power:g} ({reason})")
    else:
        holds = answer["power_holds_up_to"]
        dropped = holds < min(args.max_trials, n + MARGIN)
        print(f"{rates}: {n} trials per algorithm give power {answer['power_at_trials']:.3f} >= {args.power:g} "
              f"(two-sided exact Fisher test, alpha {args.alpha:g}); exact power saw-tooths with n: "
              + (f"it falls below again at {holds + 1}" if dropped else f"every n from {n} to {holds} reaches it"))
    print(f"The paper's {PAPER_TRIALS} trials per algorithm had power {answer['paper_power']:.3f} for these rates.")
    return 0
