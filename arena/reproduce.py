"""``arena reproduce``: the paper's experiment through the full pipeline (rendered camera -> tracker ->
agent -> evaluation) for worlds 1-3 x {DQN, DDQN}, printed beside the paper's own real-world Table I, with
Wilson intervals and Fisher's exact test, and written to a report folder (tables and figures)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from arena.demo import add_pipeline_args, start_secure_router, zenoh_flags
from arena.pipeline import Pipeline

WORLDS = ("stage1", "stage2", "stage3")
ALGOS = ("dqn", "ddqn")
# The paper's real-world Table I: success rate and episode time (s, mean and std over successes).
# The paper ran "4 iterations for each pre-trained model in each environment": 4 trials per world and
# algorithm, one per goal. arena's default protocol runs each of the four goals --trials times.
PROTOCOLS = {"paper": "the paper's: 4 trials per world and algorithm, the four goals once each",
             "arena": "arena's: the four goals x --trials each"}
EPISODE_TIME = ("episode time: mean +- sample std over successful trials (time), and over every counted trial "
                "(time, all), as the released code logged it")
PAPER = {
    ("stage1", "dqn"): (1.00, 12.59, 2.61), ("stage1", "ddqn"): (1.00, 14.20, 6.00),
    ("stage2", "dqn"): (0.50, 11.39, 4.24), ("stage2", "ddqn"): (1.00, 20.11, 5.88),
    ("stage3", "dqn"): (0.50, 20.12, 9.38), ("stage3", "ddqn"): (1.00, 22.28, 6.69),
}


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("reproduce", help="the paper's experiment: worlds 1-3 x DQN/DDQN through the full pipeline",
                       description=__doc__)
    p.add_argument("--protocol", choices=list(PROTOCOLS), default="arena",
                   help="paper: exactly the paper's evaluation, 4 trials per world and algorithm (each goal once); "
                        "arena (default): each of the four goals --trials times")
    p.add_argument("--trials", type=int, default=4,
                   help="trials per goal under --protocol arena (default 4: 16 per world and algorithm, four times "
                        "the paper's 4)")
    p.add_argument("--worlds", nargs="+", default=list(WORLDS), help="worlds to run (default stage1 stage2 stage3)")
    p.add_argument("--algos", nargs="+", choices=ALGOS, default=list(ALGOS), help="algorithms (default both)")
    p.add_argument("--models", choices=["general", "stage"], default="general",
                   help="general: the shipped ALGO_general models, never trained in any stage (default); stage: "
                        "ALGO_WORLD, each trained in the world it is tested in, as in the paper")
    p.add_argument("--out", type=Path, default=Path("reports/reproduce"), help="report folder (default reports/reproduce)")
    add_pipeline_args(p, data_dir="data/reproduce")
    p.set_defaults(func=run_reproduce)


def paper_line(world: str, algo: str) -> str:
    rate, mean, std = PAPER[(world, algo)]
    return f"paper (real robot): {100 * rate:.0f} %, {mean:.2f} +- {std:.2f} s"


def run_reproduce(args: argparse.Namespace) -> int:
    if args.trials < 1:
        raise ValueError("--trials must be at least 1")
    per_goal = 1 if args.protocol == "paper" else args.trials
    unknown = [w for w in args.worlds if w not in WORLDS]
    if unknown:
        raise ValueError(f"--worlds: the paper's worlds are {', '.join(WORLDS)}; got {', '.join(unknown)}")
    from wire.lifecycle import Shutdown

    shutdown = Shutdown()
    args.out.mkdir(parents=True, exist_ok=True)
    sessions: list[int] = []
    every_part, service_only = zenoh_flags(args)
    with Pipeline(args.data_dir, port=args.port, speed=args.speed, zenoh=every_part, echo=not args.quiet) as pipe:
        if args.secure:
            start_secure_router(pipe, every_part)
        pipe.start_service(extra=service_only)
        for world in args.worlds:
            pipe.start_scene(world, ideal=args.ideal)
            for algo in args.algos:
                model = f"{algo}_{world}" if args.models == "stage" else f"{algo}_general"
                pipe.start_agent(model)
                print(f"==> {world} {algo.upper()}: {per_goal} trial(s) x 4 goals", flush=True)
                session = pipe.run_session(name=f"reproduce {algo} {world}", world=world, algorithm=algo, model=model,
                                           trials_per_goal=per_goal,
                                           progress=lambda d, n: print(f"    {d}/{n} trials", flush=True), stop=shutdown)
                sessions.append(session.id)
        stats = _combined_stats(pipe, sessions)
        protocol = _protocol_label(args.protocol, per_goal)
        _write_report(pipe, stats, sessions, args.out, protocol)
    _print(stats, protocol)
    print(f"\nReport (tables, figures): {args.out}/")
    return 0


def _combined_stats(pipe: Pipeline, sessions: list[int]) -> dict:
    """Stats over exactly this run's sessions (the database may hold older ones)."""
    from evaluation import stats as stats_mod

    trials = [t for sid in sessions for t in pipe.api.session_trials(sid)]
    return stats_mod.compute(t for t in trials if t.outcome is not None).model_dump(mode="json")


def _protocol_label(protocol: str, per_goal: int) -> str:
    if protocol == "paper":
        return f"protocol: {PROTOCOLS['paper']}"
    return f"protocol: arena's, the four goals x {per_goal} each ({4 * per_goal} trials per world and algorithm)"


def _print(stats: dict, protocol: str) -> None:
    """Table I as ``domain.stats`` renders it, the paper's figures under each row."""
    from domain.stats import TableRow, format_header, format_row

    rows = [(f"{r['world']} {r['algorithm'].upper()}", TableRow.from_dict(r), r) for r in stats["rows"]]
    spl = any(table.spl is not None for _, table, _ in rows)
    print("\nTable I analogue (simulated camera -> tracker -> agent -> evaluation):")
    print(f"{protocol}; {EPISODE_TIME}")
    print(format_header(spl=spl))
    for label, table, row in rows:
        print(format_row(label, table, spl=spl))
        if (row["world"], row["algorithm"]) in PAPER:
            print(f"{'':18s} {paper_line(row['world'], row['algorithm'])}")
    for cmp in stats["comparisons"]:
        print(f"  Fisher's exact test {cmp['world']}: {cmp['a'].upper()} vs {cmp['b'].upper()} p = {cmp['p_value']:.3f}")


def _write_report(pipe: Pipeline, stats: dict, sessions: list[int], out: Path, protocol: str) -> None:
    from evaluation import table_export
    from evaluation.stats import Stats

    model = Stats.model_validate(stats)
    (out / "table.json").write_text(json.dumps({"sessions": sessions, "protocol": protocol, "stats": stats, "paper": {
        f"{w}/{a}": {"success_rate": r, "episode_time_mean": m, "episode_time_std": s} for (w, a), (r, m, s) in PAPER.items()}},
        indent=2))
    (out / "table.csv").write_text(table_export.to_csv(model))
    label = protocol[:1].upper() + protocol[1:]
    (out / "table.html").write_text(table_export.to_html(model, label))
    (out / "table.tex").write_text(table_export.to_latex(model, label))
    _plot_success(stats, out / "success_rate.png")
    _plot_trajectories(pipe, sessions, out)


def _plot_success(stats: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    rows = [r for r in stats["rows"] if r["success_rate"] is not None]
    labels = [f"{r['world']}\n{r['algorithm'].upper()}" for r in rows]
    rate = np.array([r["success_rate"] for r in rows])
    ci = np.array([r["success_ci95"] or (r["success_rate"],) * 2 for r in rows])
    x = np.arange(len(rows))
    fig, ax = plt.subplots(figsize=(max(6, len(rows) * 1.1), 4))
    ax.bar(x - 0.18, rate, 0.36, yerr=[rate - ci[:, 0], ci[:, 1] - rate], capsize=4, label="this run (Wilson 95 %)")
    paper = [PAPER.get((r["world"], r["algorithm"]), (np.nan,))[0] for r in rows]
    ax.bar(x + 0.18, paper, 0.36, label="paper, real robot", color="0.6")
    ax.set_xticks(x, labels)
    ax.set_ylim(0, 1.05)
    ax.set_ylabel("success rate")
    ax.legend(loc="lower left")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _plot_trajectories(pipe: Pipeline, sessions: list[int], out: Path) -> None:
    import numpy as np

    from agent.plots import plot_trajectories
    from domain.task import TaskConfig
    from domain.world import load_world

    for sid in sessions:
        session = pipe.api.session(sid)
        world = load_world(session.world)
        trials = []
        for t in pipe.api.session_trials(sid):
            samples = pipe.api.trajectory(t.id, source="tracker")
            if samples:
                trials.append({"goal_index": t.goal_index, "outcome": t.outcome and t.outcome.value,
                               "path": np.array([[s.x, s.y] for s in samples])})
        goals = [(g.x, g.y) for g in session.plan.goals]
        plot_trajectories(world, goals, trials, out / f"trajectories_{session.world}_{session.algorithm}.png",
                          goal_radius=TaskConfig.paper().goal_radius, title=session.name)
