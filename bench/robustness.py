"""How each shipped model's success moves when one part of the realistic model gets worse.

Baseline: `arena evaluate`'s defaults (realistic LDS-01 with 1 % base dropout, noise x1, 0.05 s command
latency, starts jittered +-0.25 m / +-30 deg). One axis at a time: base (zero-return) dropout 0 / 5 / 20 %
(glancing dropouts on top, as always), range noise x3, command latency 0 / 0.1 / 0.2 s. Worlds: the
held-out set (20 generated worlds + stage1-4), 4 goals x ``--trials`` per world, epsilon 0, seed 0.

    python bench/robustness.py [--trials 3] [--processes 2]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from agent.eval_jobs import Job, pooled, run_jobs  # noqa: E402
from agent.evaluate import Conditions  # noqa: E402
from bench.models import MODELS, STAGES  # noqa: E402
from bench.report import table, write_section  # noqa: E402
from sim.procgen import held_out_paths  # noqa: E402

CONDITIONS = [
    ("baseline", Conditions()),
    ("dropout 0 %", Conditions(dropout=0.0)),
    ("dropout 5 %", Conditions(dropout=0.05)),
    ("dropout 20 %", Conditions(dropout=0.20)),
    ("noise x3", Conditions(noise=3.0)),
    ("latency 0 s", Conditions(latency=0.0)),
    ("latency 0.1 s", Conditions(latency=0.1)),
    ("latency 0.2 s", Conditions(latency=0.2)),
]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--trials", type=int, default=3, help="trials per goal and world (default 3)")
    parser.add_argument("--processes", type=int, default=None, help="worker processes (default: all cores)")
    args = parser.parse_args()
    worlds = [str(p) for p in held_out_paths()] + STAGES
    jobs = [Job(m, w, args.trials, c) for m in MODELS for _, c in CONDITIONS for w in worlds]
    results = iter(run_jobs(jobs, args.processes))
    rows = []
    for m in MODELS:
        cells = []
        for _ in CONDITIONS:
            r = pooled([next(results) for _ in worlds])
            cells.append(f"{100 * r['success_rate']:.0f} %")
        rows.append([f"`{m}`", *cells])
        print(" | ".join(rows[-1]), flush=True)
    n = len(worlds) * 4 * args.trials
    body = ("## Robustness of the shipped models (`python bench/robustness.py`)\n\n"
            f"Success over the held-out set (20 generated worlds + stage1-4, {n} trials per cell: 4 goals x "
            f"{args.trials} trials per world, epsilon 0, starts jittered +-0.25 m / +-30 deg). *Baseline*: the "
            "realistic models as `arena evaluate` runs them (1 % base dropout, noise x1, 0.05 s latency); every "
            "other column changes one parameter of the baseline. Dropout is the base probability that a beam "
            "returns nothing (published as 0.0), with the glancing-incidence dropouts on top.\n\n"
            + table(["model", *(name for name, _ in CONDITIONS)], rows)
            + f"\n\nCommand: `.venv/bin/python bench/robustness.py --trials {args.trials}`")
    write_section("robustness", body)


if __name__ == "__main__":
    main()
