"""The DQN-vs-DDQN study's summary for BENCHMARKS.md, read from a finished ``arena study`` folder.

    .venv/bin/arena study --seeds 5 --preset fast --out studies/fast5      # the study itself
    .venv/bin/python bench/study.py studies/fast5 [--write]

Prints (and with ``--write`` records) the across-seed success per world and algorithm, DDQN's probability
of improving on DQN, the overestimation gap, and the time the study took: the wall time of its last run
(``last_run.json``, which counts only the jobs that run ran) and the CPU time of every job, from which the
wall time on an otherwise idle machine with ``--workers`` cores follows as CPU / workers at best. The 90-min
target is judged on the measured wall time; the CPU bound is shown beside it, never instead of it.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from bench.report import table, write_section  # noqa: E402

TARGET_MIN = 90.0


def _ci(row, name: str) -> str:
    return f"{100 * row[name]:.1f} [{100 * row[name + '_ci95_low']:.1f}-{100 * row[name + '_ci95_high']:.1f}]"


def cpu_seconds(folder: Path) -> tuple[float, float]:
    """(training CPU s, evaluation CPU s) summed over every job of the study."""
    train = sum(json.loads(p.read_text())["this_process_cpu_s"] for p in folder.glob("runs/*/done.json"))
    evaluate = sum(json.loads(p.read_text())["cpu_s"] for p in folder.glob("evaluations/*/*.json"))
    return train, evaluate


def summary(folder: Path) -> str:
    tables = folder / "tables"
    across = pd.read_csv(tables / "across_seeds.csv")
    compare = pd.read_csv(tables / "comparisons.csv")
    training = pd.read_csv(tables / "training.csv")
    spec = json.loads((folder / "study.json").read_text())
    last = json.loads((folder / "last_run.json").read_text())
    rows = []
    for world in [w for w in across.world.unique()]:
        mine = across[across.world == world].set_index("algo")
        cmp = compare[compare.world == world]
        poi = ("-" if cmp.empty else f"{cmp.iloc[0].p_improvement:.2f} [{cmp.iloc[0].p_improvement_ci95_low:.2f}-"
               f"{cmp.iloc[0].p_improvement_ci95_high:.2f}]")
        fisher = "-" if cmp.empty else f"{cmp.iloc[0].pooled_fisher_p:.3g}"
        rows.append([world, *(_ci(mine.loc[a], "mean") if a in mine.index else "-" for a in ("dqn", "ddqn")),
                     *(_ci(mine.loc[a], "iqm") if a in mine.index else "-" for a in ("dqn", "ddqn")), poi, fisher])
    success = table(["world", "DQN mean [95 % CI]", "DDQN mean [95 % CI]", "DQN IQM", "DDQN IQM",
                     "P(DDQN > DQN) [95 % CI]", "pooled Fisher p"], rows)
    gap_rows = []
    for world, group in training.groupby("trained_on"):
        cells = []
        for algo in ("dqn", "ddqn"):
            g = group[group.algo == algo].overestimation_late
            to95 = group[group.algo == algo].episodes_to_95
            reached = to95.dropna()
            cells += [f"{g.median():.1f} ({g.min():.1f} to {g.max():.1f})",
                      f"{reached.median():.0f} ({len(reached)}/{len(to95)} seeds)" if len(reached) else f"never (0/{len(to95)})"]
        gap_rows.append([world, *cells])
    gaps = table(["trained on", "DQN max-Q minus return, late: median (range)", "DQN episodes to 95 %",
                  "DDQN max-Q minus return", "DDQN episodes to 95 %"], gap_rows)
    train_cpu, eval_cpu = cpu_seconds(folder)
    workers = last["workers"]
    wall_min = last["wall_s"] / 60
    bound_min = (train_cpu + eval_cpu) / workers / 60
    complete = last["skipped"] == 0
    verdict = ("meets" if wall_min <= TARGET_MIN else "misses") if complete else "not measured (a resumed run)"
    command = spec.get("command") or "arena study"
    where = "on the held-out set and the worlds named" if spec["preset"] == "general" else "in its own world"
    protocol = "the 4 goals once each" if spec["protocol"] == "paper" else f"4 goals x {spec['trials']} trials"
    return "\n\n".join([
        f"`{command}`: {len(training)} trainings ({spec['preset']} preset, seeds 1-{spec['seeds']}), each model "
        f"evaluated {where}, {protocol}, realistic LDS-01 and actuation, starts jittered by "
        "+-0.25 m and +-30 deg. Success across seeds: mean and interquartile mean with stratified bootstrap 95 % "
        "intervals (rliable); P(DDQN > DQN): rliable's probability of improvement, seeds as runs. The full "
        f"report, with every number in a CSV beside it: `{folder}/report.md`.",
        success,
        "Overestimation, the mechanism behind the paper's claim: mean max-Q of the online network on the states "
        "visited minus the discounted return actually obtained from them, over the last fifth of training "
        "(median and range over seeds), and the training episodes until the last 100 reached 95 % success.",
        gaps,
        f"Time: {wall_min:.1f} min wall for the whole study on {workers} workers; jobs' CPU {train_cpu / 60:.1f} min "
        f"training + {eval_cpu / 60:.1f} min evaluation, so at best {bound_min:.1f} min on {workers} otherwise idle "
        f"cores. Target <= {TARGET_MIN:.0f} min wall: {verdict} (measured wall time).",
        f"Command: `.venv/bin/python bench/study.py {folder}`",
    ])


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("folder", type=Path, help="a finished study folder, e.g. studies/fast5")
    p.add_argument("--write", action="store_true", help="record the section in BENCHMARKS.md")
    p.add_argument("--note", help="what the figures cannot know, e.g. what else ran on the machine meanwhile")
    args = p.parse_args()
    body = "## DQN vs DDQN over seeds (`arena study`, `python bench/study.py`)\n\n" + summary(args.folder)
    if args.note:
        body += f"\n\nNote: {args.note}"
    print(body)
    if args.write:
        write_section("study", body)
    return 0


if __name__ == "__main__":
    sys.exit(main())
