"""Every shipped model under the conditions a real trial is predicted by, on worlds it never saw.

`arena evaluate`'s protocol (4 goals x 25 trials per world, epsilon 0, seed 0) with the realistic LDS-01
and actuation models and starts jittered by +-0.25 m / +-30 deg (the defaults), on stage1-4 and the 20
committed held-out generated worlds, for the six stage models and the two general ones. For comparison,
the stage models on their own world in the ideal simulator with the old +-0.05 m / +-0.1 rad jitter: the
figure this table used to show. Targets (issue: real-world validity): ``ddqn_general`` >= 97 % over the
held-out set (20 generated worlds + stage1-4) and >= 99 % on each of stage1-3.

    python bench/models.py [--trials 25] [--processes 2] [--also LABEL=MODEL_FILE ...]

``--also`` adds rows for model files that are not shipped (e.g. an earlier training run's choice), to compare.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from agent.eval_jobs import Job, pooled, run_jobs  # noqa: E402
from agent.evaluate import Conditions  # noqa: E402
from agent.model_file import load_model  # noqa: E402
from bench.report import table, write_section  # noqa: E402
from domain.stats import wilson_interval  # noqa: E402
from sim.procgen import held_out_paths  # noqa: E402

MODELS = [f"{a}_stage{k}" for k in (1, 2, 3) for a in ("dqn", "ddqn")] + ["dqn_general", "ddqn_general"]
STAGES = [f"stage{k}" for k in (1, 2, 3, 4)]
OLD_JITTER = (0.05, 0.1)


def pct(r: dict) -> str:
    return f"{100 * r['success_rate']:.0f} %"


def pct_ci(r: dict) -> str:
    low, high = wilson_interval(r["successes"], r["trials"])
    return f"{100 * r['success_rate']:.1f} % [{100 * low:.1f}-{100 * high:.1f}]"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--trials", type=int, default=25, help="trials per goal (default 25)")
    parser.add_argument("--processes", type=int, default=None, help="worker processes (default: all cores)")
    parser.add_argument("--also", action="append", default=[], metavar="LABEL=MODEL_FILE",
                        help="an extra, unshipped model to compare (repeatable)")
    args = parser.parse_args()
    extra = dict(item.split("=", 1) for item in args.also)
    models = MODELS + list(extra.values())
    generated = [str(p) for p in held_out_paths()]
    worlds = STAGES + generated
    jobs = [Job(m, w, args.trials) for m in models for w in worlds]
    ideal = [Job(m, m.split("_")[1], args.trials, Conditions(ideal=True), OLD_JITTER) for m in MODELS[:6]]
    results = run_jobs(jobs + ideal, args.processes)
    by = {(j.model, j.world): r for j, r in zip(jobs, results)}
    ideal_by = {j.model: r for j, r in zip(ideal, results[len(jobs):])}

    rows, verdicts, commands = [], [], []
    labels = {**{m: m for m in MODELS}, **{path: label for label, path in extra.items()}}
    for m in models:
        meta = load_model(m).metadata
        gen = pooled([by[m, w] for w in generated])
        held = pooled([by[m, w] for w in worlds])
        own = meta["world"]
        rows.append([labels[m], own, *(pct(by[m, s]) for s in STAGES), pct(gen), pct_ci(held), held["collisions"],
                     held["timeouts"], pct(ideal_by[m]) if m in ideal_by else "-",
                     f"{meta['training']['episodes']} / {meta['training']['env_steps'] / 1e6:.2f} M / "
                     f"{meta['training']['wall_s'] / 60:.0f} min"])
        if m in MODELS:
            commands.append(f"    {meta['training']['command']}")
        print(" | ".join(str(c) for c in rows[-1]), flush=True)
    g = "ddqn_general"
    held = pooled([by[g, w] for w in worlds])
    verdicts.append(f"- `ddqn_general` over the held-out set: {pct_ci(held)} (target >= 97 %: "
                    f"**{'met' if held['success_rate'] >= 0.97 else 'missed'}**)")
    for s in STAGES[:3]:
        r = by[g, s]
        verdicts.append(f"- `ddqn_general` on {s}: {r['successes']}/{r['trials']} = {pct(r)} (target >= 99 %: "
                        f"**{'met' if r['success_rate'] >= 0.99 else 'missed'}**)")
    body = ("## Shipped models, realistic sensor and actuation, held-out worlds (`python bench/models.py`)\n\n"
            f"`arena evaluate` defaults: realistic LDS-01 (no return = 0.0, distance-dependent noise, dropouts, "
            f"rear mount, 0.2 s sweep) and Burger actuation (firmware wheel clamp, acceleration limits, 0.05 s "
            f"latency, motor noise), starts jittered +-0.25 m / +-30 deg, epsilon 0, {args.trials} trials x 4 goals "
            f"per world. *generated*: the 20 committed held-out worlds pooled ({20 * 4 * args.trials} trials); "
            "*held-out set*: those plus stage1-4, with the Wilson 95 % interval. *Ideal, own world*: the same "
            "model in the paper's ideal simulator on the world it was trained on, with the old +-0.05 m / "
            "+-0.1 rad jitter (what this table showed before; only there do the stage models look perfect). "
            "No model was trained on any held-out world; the stage models were trained on one stage each "
            "(their own column is not held out for them). Since 859f887 the generated worlds hold *pockets* (two or "
            "three boxes joined into an L or a U) and more obstacles on average: figures recorded before that "
            "(94.2 % for `ddqn_general` over the held-out set) were on easier arenas, not comparable with these.\n\n"
            + table(["model", "trained on", *STAGES, "generated", "held-out set [95 % CI]", "collisions",
                     "timeouts", "ideal, own world", "training (episodes / env steps / wall)"], rows)
            + "\n\n" + "\n".join(verdicts)
            + (f"\n\nExtra rows (`--also`, not shipped): {', '.join(f'*{k}* = `{v}`' for k, v in extra.items())}."
               if extra else "")
            + "\n\nTrained one at a time (the general ones two at a time, one core each) on this machine with:\n\n"
            + "\n".join(commands)
            + f"\n\nCommand: `.venv/bin/python bench/models.py --trials {args.trials}`")
    write_section("models", body)


if __name__ == "__main__":
    main()
