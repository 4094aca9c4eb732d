"""A study's report: ``report.md`` with the figures beside it and every table as CSV, JSON and booktabs
LaTeX. Every number the text quotes is read from a table that is written next to it (``tables/``), and
``trials.csv`` holds each evaluated trial, so a reader can check any figure."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

from study import analysis
from study.schedule import Plan
from study.spec import StudySpec


def write_table(df: pd.DataFrame, folder: Path, name: str) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    df.to_csv(folder / f"{name}.csv", index=False)
    (folder / f"{name}.json").write_text(df.to_json(orient="records", indent=2, double_precision=6) + "\n")
    (folder / f"{name}.tex").write_text("% requires \\usepackage{booktabs}\n"
                                        + df.to_latex(index=False, escape=True, float_format="%.3f", na_rep="--"))


def trials_table(plan: Plan) -> pd.DataFrame:
    rows = []
    for jobs in plan.evaluations.values():
        for job in jobs:
            if job.done():
                result = json.loads(job.out.read_text())
                rows += [{"algo": job.algo, "trained_on": job.trained_on, "seed": job.seed, "world": result["world"],
                          **t} for t in result["trials"]]
    return pd.DataFrame(rows)


def _plot_curves(curves: dict, path: Path, ylabel: str, title: str, values: bool = False) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    worlds = sorted({w for _, w in curves})
    fig, axes = plt.subplots(1, len(worlds), figsize=(4.5 * len(worlds), 3.6), squeeze=False)
    colours = {"dqn": "tab:blue", "ddqn": "tab:orange"}
    for ax, world in zip(axes[0], worlds):
        for (algo, w), curve in sorted(curves.items()):
            if w != world:
                continue
            parts = curve if values else (curve,)
            for part, style, what in zip(parts, ("-", "--"), ("mean max-Q", "discounted return")):
                label = f"{algo.upper()} {what}" if values else f"{algo.upper()} ({part.seeds} seeds)"
                ax.plot(part.x, part.mean, style, color=colours.get(algo), label=label)
                ax.fill_between(part.x, part.low, part.high, color=colours.get(algo), alpha=0.2)
        ax.set_title(world)
        ax.set_xlabel("training episode")
        ax.set_ylabel(ylabel)
        ax.legend(fontsize=7)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _pct(x: float | None) -> str:
    return "n/a" if x is None or (isinstance(x, float) and np.isnan(x)) else f"{100 * x:.1f} %"


def conclusion(across: pd.DataFrame, compare: pd.DataFrame, runs: pd.DataFrame, spec: StudySpec) -> str:
    """The paragraph on what the numbers say about the paper's conclusion, each figure from a table."""
    lines = []
    overall = compare[compare.world == "all"] if len(compare) else compare
    row = overall.iloc[0] if len(overall) else (compare.iloc[0] if len(compare) else None)
    if row is not None:
        where = "over all worlds" if row.world == "all" else f"in {row.world}"
        lo, hi = row.p_improvement_ci95_low, row.p_improvement_ci95_high
        verdict = ("DDQN improves on DQN" if lo > 0.5 else "DQN improves on DDQN" if hi < 0.5
                   else "neither algorithm is shown to improve on the other")
        lines.append(f"{where.capitalize()}, the probability that a DDQN seed beats a DQN seed is "
                     f"{row.p_improvement:.2f} (95 % CI {lo:.2f}-{hi:.2f}; `tables/comparisons.csv`): {verdict}.")
    for _, r in (compare[compare.world != "all"].iterrows() if len(compare) else []):
        if r.p_improvement_ci95_low > 0.5 or r.p_improvement_ci95_high < 0.5:
            better = "DDQN" if r.p_improvement_ci95_low > 0.5 else "DQN"
            lines.append(f"In {r.world} the interval excludes 0.5 ({r.p_improvement_ci95_low:.2f}-"
                         f"{r.p_improvement_ci95_high:.2f}): {better} is better there.")
    if len(runs):
        gap = runs.groupby("algo").overestimation_late.median()
        if {"dqn", "ddqn"} <= set(gap.index):
            lines.append(f"Late in training the median gap between mean max-Q and the return obtained is "
                         f"{gap['dqn']:.1f} for DQN and {gap['ddqn']:.1f} for DDQN (`tables/training.csv`, "
                         "`overestimation_late`): " + ("DQN's estimates sit further above what it obtains, the "
                                                        "overestimation DDQN is meant to remove."
                                                        if gap["dqn"] > gap["ddqn"] else
                                                        "the overestimation DDQN is meant to remove does not show here."))
    lines.append(f"These results are from simulation ({spec.protocol_label}; realistic LDS-01 and actuation models, "
                 "starts jittered by +-0.25 m and +-30 deg), with {seeds} training seeds per algorithm and world; "
                 "the paper's real-robot Table I (4 trials per pair, DQN 100 / 50 / 50 %, DDQN 100 / 100 / 100 %) "
                 "cannot be confirmed or refuted by it: its own 4/4 vs 2/4 has Fisher p = 0.43, and a 4-trial "
                 "comparison of 100 % vs 50 % has power 0.06 (`arena study plan --p1 1 --p2 0.5`)."
                 .format(seeds=spec.seeds))
    return " ".join(lines)


def write_report(spec: StudySpec, plan: Plan, out: Path, elapsed: dict | None = None) -> Path:
    out = Path(out)
    tables, figures = out / "tables", out / "figures"
    figures.mkdir(parents=True, exist_ok=True)
    models = analysis.model_table(plan)
    if models.empty:
        raise ValueError(f"{out}: no evaluation has finished yet; run the study first")
    across, compare = analysis.across_seeds(models), analysis.comparisons(models)
    runs, learning, values = analysis.training_tables(plan)
    for name, df in (("models", models), ("across_seeds", across), ("comparisons", compare), ("training", runs)):
        write_table(df, tables, name)
    trials_table(plan).to_csv(tables / "trials.csv", index=False)
    _plot_curves(learning, figures / "learning_curves.png", f"training success, last {analysis.WINDOW} episodes",
                 "Learning curves: mean over seeds, 95 % bootstrap band")
    _plot_curves(values, figures / "overestimation.png", "value", "Mean max-Q (solid) vs discounted return obtained "
                 "(dashed): mean over seeds, 95 % bootstrap band", values=True)
    md = _markdown(spec, models, across, compare, runs, elapsed or {})
    (out / "report.md").write_text(md)
    return out / "report.md"


def _md_table(df: pd.DataFrame, columns: list[str]) -> str:
    def cell(v):
        if v is None or (isinstance(v, float) and np.isnan(v)):
            return "-"
        return f"{v:.3f}" if isinstance(v, float) else str(v)

    head = "| " + " | ".join(columns) + " |\n|" + "---|" * len(columns) + "\n"
    return head + "".join("| " + " | ".join(cell(r[c]) for c in columns) + " |\n" for _, r in df.iterrows())


def _markdown(spec: StudySpec, models, across, compare, runs, elapsed: dict) -> str:
    per_model = models.assign(time=models.episode_time_mean, time_all=models.episode_time_all_mean)
    parts = [
        "# DQN vs DDQN: multi-seed study\n",
        f"Command: `{spec.command or 'arena study'}`\n",
        f"Algorithms {', '.join(a.upper() for a in spec.algos)}; training worlds "
        f"{', '.join(spec.training_worlds)}; {spec.seeds} seeds each; preset `{spec.preset}`"
        + (f", {spec.episodes} episodes per training" if spec.episodes else ", the preset's episodes per world")
        + f". Evaluation: {spec.protocol_label}; realistic LDS-01 and actuation models; starts jittered by "
        "+-0.25 m and +-30 deg; greedy policy."
        + (f" Wall time {elapsed['wall_s'] / 60:.1f} min on {elapsed['workers']} workers ({elapsed['ran']} jobs run, "
           f"{elapsed['skipped']} already done)." if elapsed else "") + "\n",
        "## What the numbers say\n", conclusion(across, compare, runs, spec) + "\n",
        "## Per model (`tables/models.csv`)\n",
        "Episode time: `episode_time_mean` / `_std` over successful trials (as Table I), `episode_time_all_mean` / "
        "`_std` over every counted trial (as the released code logged it); sample std.\n",
        _md_table(per_model, ["algo", "world", "seed", "successes", "trials", "success_rate", "success_ci95_low",
                              "success_ci95_high", "episode_time_mean", "episode_time_std", "episode_time_all_mean",
                              "episode_time_all_std", "spl", "collisions", "timeouts"]),
        "## Across seeds (`tables/across_seeds.csv`)\n",
        "Success rate: mean and interquartile mean over seeds with stratified bootstrap 95 % intervals "
        f"(rliable, {analysis.REPS:,} resamples); `all`: every world a task.\n",
        _md_table(across, ["world", "algo", "seeds", "mean", "mean_ci95_low", "mean_ci95_high", "iqm", "iqm_ci95_low",
                           "iqm_ci95_high", "seed_min", "seed_max"]),
    ]
    if len(compare):
        parts += ["## DDQN vs DQN (`tables/comparisons.csv`)\n",
                  "`p_improvement`: the probability that a DDQN seed scores above a DQN seed (rliable), with its "
                  f"95 % interval. `pooled_fisher_p`: two-sided Fisher test on the pooled counts. Caveat: "
                  f"{analysis.POOLED_CAVEAT}.\n",
                  _md_table(compare, ["world", "p_improvement", "p_improvement_ci95_low", "p_improvement_ci95_high",
                                      "a_successes", "a_trials", "b_successes", "b_trials", "pooled_fisher_p"])]
    if len(runs):
        parts += ["## Training (`tables/training.csv`)\n",
                  f"`episodes_to_95`: training episodes until the success of the last {analysis.WINDOW} first "
                  "reached 95 % (with exploration on; empty: never). `overestimation_late`: mean max-Q minus the "
                  "discounted return obtained, over the last fifth of training (the return is the epsilon-greedy "
                  "behaviour's and a timeout cuts it short).\n",
                  _md_table(runs, ["algo", "trained_on", "seed", "episodes", "episodes_to_95", "final_success_100",
                                   "q_max_mean_late", "return_mean_late", "overestimation_late"]),
                  "![learning curves](figures/learning_curves.png)\n",
                  "![overestimation](figures/overestimation.png)\n"]
    return "\n".join(parts)
