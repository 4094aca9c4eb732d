"""``arena study``: the paper's DQN-vs-DDQN question asked with enough seeds and trials to answer it.

``arena study --algos dqn ddqn --worlds stage1 stage2 stage3 --seeds 5 --preset fast --out studies/NAME``
trains every (algorithm, world, seed), evaluates every model (in its own world; a ``general`` model in every
world named and on the held-out set) with the realistic sensor and actuation models, and writes
``studies/NAME/report.md`` with its tables (CSV, JSON, LaTeX) and figures. Rerun the same command to
resume: what is done is skipped, a killed training resumes from its checkpoint. Jobs run on a local
process pool (every core, one torch thread each) or, with ``--ray ADDRESS``, on a Ray cluster.

``arena study plan`` answers "how many trials do I need" before any robot moves: the trials per algorithm
at which a two-sided exact Fisher test tells two success rates apart with the wanted power, and the power
the paper's own 4 trials per algorithm and world had (:mod:`domain.fisher_power`).
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import sys
import time
from pathlib import Path

from domain.fisher_power import MARGIN, PAPER_TRIALS, plan


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("study", help="the DQN-vs-DDQN study: train every seed, evaluate, report (and plan)",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--algos", nargs="+", choices=["dqn", "ddqn"], default=["dqn", "ddqn"], help="default both")
    p.add_argument("--worlds", nargs="+", default=["stage1", "stage2", "stage3"],
                   help="training (and evaluation) worlds, default stage1 stage2 stage3; with --preset general the "
                        "evaluation worlds besides the held-out set")
    p.add_argument("--seeds", type=int, default=5, help="training seeds per algorithm and world (1..N, default 5)")
    p.add_argument("--preset", choices=["paper", "fast", "general"], default="fast",
                   help="arena train's preset (default fast)")
    p.add_argument("--episodes", type=int, help="episodes per training (default: the preset's for each world)")
    p.add_argument("--protocol", choices=["arena", "paper"], default="arena",
                   help="arena (default): each goal --trials times; paper: each goal once, the paper's 4 trials")
    p.add_argument("--trials", type=int, default=25, help="trials per goal under --protocol arena (default 25)")
    p.add_argument("--workers", type=int, help="parallel jobs (default: every core)")
    p.add_argument("--ray", metavar="ADDRESS", help="run the jobs on a Ray cluster (e.g. auto, ray://HOST:10001; "
                                                     "'local': Ray's local mode in this process); needs arena[ray]")
    p.add_argument("--out", type=Path, help="the study folder, e.g. studies/NAME (required unless `plan`)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=_study)
    study = p.add_subparsers(dest="study_command", metavar="SUBCOMMAND")
    plan = study.add_parser("plan", help="trials per algorithm an exact Fisher test needs to tell two rates apart",
                            description=_plan.__doc__)
    plan.add_argument("--p1", type=float, required=True, help="one algorithm's expected success rate, e.g. 1.0")
    plan.add_argument("--p2", type=float, required=True, help="the other's, e.g. 0.5")
    plan.add_argument("--alpha", type=float, default=0.05, help="two-sided significance level (default 0.05)")
    plan.add_argument("--power", type=float, default=0.8, help="wanted power (default 0.8)")
    plan.add_argument("--max-trials", type=int, default=500, help="search limit, trials per algorithm (default 500)")
    plan.add_argument("--json", action="store_true", help="print the answer as JSON")
    plan.set_defaults(func=_plan)


def _plan(args: argparse.Namespace) -> int:
    """The trials per algorithm that a two-sided exact Fisher test needs to tell success rates P1 and P2 apart
    with the given power, and the power that the paper's 4 trials per algorithm and world had."""
    answer = plan(args.p1, args.p2, args.alpha, args.power, args.max_trials)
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


def _study(args: argparse.Namespace) -> int:
    """Plan, run and report a study."""
    from study.executors import RayExecutor, local_pool
    from study.report import write_report
    from study.schedule import plan_jobs, run_plan
    from study.spec import StudySpec, load_or_store

    if args.out is None:
        raise ValueError("--out is required (the study folder, e.g. studies/fast5)")
    if args.preset == "general" and args.worlds != ["stage1", "stage2", "stage3"]:
        print("note: --preset general trains in generated arenas; --worlds only adds evaluation worlds", file=sys.stderr)
    command = "arena " + shlex.join(sys.argv[1:])
    spec = StudySpec(algos=tuple(args.algos), worlds=tuple(args.worlds), seeds=args.seeds, preset=args.preset,
                     episodes=args.episodes, protocol=args.protocol, trials=args.trials, command=command)
    spec = load_or_store(spec, args.out)
    plan = plan_jobs(spec, args.out)
    if args.ray:
        executor = RayExecutor(address=None if args.ray == "local" else args.ray, local_mode=args.ray == "local",
                               workers=args.workers)
    else:
        executor = local_pool(args.workers)
    workers = args.workers or (1 if args.ray == "local" else os.cpu_count())
    print(f"study {args.out}: {len(plan.trainings)} trainings, {plan.jobs - len(plan.trainings)} evaluations "
          f"({'Ray ' + args.ray if args.ray else f'{workers} local workers'})", flush=True)
    started = time.monotonic()
    with executor:
        outcome = run_plan(plan, executor, progress=not args.no_progress)
    elapsed = {"wall_s": time.monotonic() - started, "workers": workers, "ran": outcome.ran, "skipped": outcome.skipped}
    (args.out / "last_run.json").write_text(json.dumps({**elapsed, "failed": outcome.failed}, indent=2) + "\n")
    for failure in outcome.failed:
        print(f"failed: {failure}", file=sys.stderr)
    report = write_report(spec, plan, args.out, elapsed)
    print(f"{outcome.ran} jobs run, {outcome.skipped} already done, {len(outcome.failed)} failed, "
          f"{elapsed['wall_s'] / 60:.1f} min; report: {report}")
    return 1 if outcome.failed else 0
