"""What ``arena train``, ``arena evaluate`` and ``arena plot`` do once their arguments are parsed."""

from __future__ import annotations

import argparse
import json
import math
import shlex
import signal
from pathlib import Path

from agent.config import preset_config


def train_command(args: argparse.Namespace) -> int:
    from agent.config import GENERATED
    from agent.metrics import read_metrics
    from agent.plots import plot_training
    from agent.run_files import METRICS
    from agent.train import load_run_config, train
    from wire.lifecycle import Shutdown

    out = Path(args.out)
    if args.resume:
        config = load_run_config(out)
        for name in ("algo", "world"):
            given = getattr(args, name)
            if given is not None and given != getattr(config, name):
                raise ValueError(f"--{name} {given} does not match the run in {out} ({getattr(config, name)})")
        if args.episodes is not None:  # the model file's command records how the run got its episodes
            more = shlex.join(["arena", "train", "--out", str(out), "--resume", "--episodes", str(args.episodes)])
            config = config.replace(episodes=args.episodes, command=f"{config.command} && {more}")
    else:
        world = args.world or (GENERATED if args.preset == "general" else None)
        if not (args.algo and world):
            raise ValueError("--algo and --world are required (unless --resume, or --preset general)")
        if args.preset == "general" and world != GENERATED:
            raise ValueError(f"--preset general trains in generated arenas; leave out --world (got {world!r})")
        config = preset_config(args.preset, algo=args.algo, world=world, episodes=args.episodes, seed=args.seed)
        command = ["arena", "train", "--algo", config.algo, *(["--world", world] if world != GENERATED else []),
                   "--episodes", str(config.episodes), "--seed", str(config.seed), "--preset", config.preset,
                   "--out", str(out)]
        config = config.replace(command=shlex.join(command))
    previous = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)}
    shutdown = Shutdown()  # Ctrl-C / SIGTERM: finish the step, checkpoint, stop
    try:
        progress = train(config, out, resume=args.resume, stop=lambda: shutdown.requested,
                         progress_bar=not args.no_progress)
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    curve = plot_training([(config.algo.upper(), read_metrics(out / METRICS))], out / "training_curve.png",
                          title=f"{config.algo.upper()} on {config.world}")
    done = progress.episodes >= config.episodes
    print(f"{'finished' if done else 'stopped'} after {progress.episodes} episodes, {progress.env_steps} env steps, "
          f"{progress.wall_s:.0f} s; model {out / 'model.pt'}, curve {curve}")
    return 0 if done else 130


def evaluate_command(args: argparse.Namespace) -> int:
    from agent.evaluate import Conditions, evaluate_worlds, format_evaluation, format_worlds
    from agent.model_file import load_model
    from agent.networks import configure_torch_for_cpu
    from agent.plots import plot_trajectories
    from domain.task import task_config
    from sim.procgen import world_set

    if args.jitter[0] < 0 or args.jitter[1] < 0:
        raise ValueError(f"--jitter must be >= 0, got {args.jitter}")
    if args.dropout is not None and not 0 <= args.dropout <= 1:
        raise ValueError(f"--dropout must be a probability in [0, 1], got {args.dropout}")
    if args.latency is not None and not 0 <= args.latency <= 1:
        raise ValueError(f"--latency must be in [0, 1] s, got {args.latency}")
    if args.latency is not None and args.ideal:
        raise ValueError("--latency applies to the realistic actuation model, not with --ideal")
    if not args.noise >= 0:
        raise ValueError(f"--noise must be >= 0, got {args.noise}")
    configure_torch_for_cpu(1)
    model = load_model(args.model)
    worlds = world_set(args.worlds or args.world)
    task = task_config(model.metadata.get("task", "paper"))
    conditions = Conditions(ideal=args.ideal, latency=args.latency, dropout=args.dropout, noise=args.noise)
    jitter = (args.jitter[0], math.radians(args.jitter[1]))
    context = dict(model=model.source, algorithm=model.algorithm, trained_on=model.world, epsilon=args.epsilon,
                   seed=args.seed, trials_per_goal=args.trials, conditions=conditions.describe(),
                   jitter=[args.jitter[0], args.jitter[1]])
    rows, overall, trials_of = evaluate_worlds(model, worlds, task, args.trials, args.epsilon, args.seed, conditions,
                                               jitter, context)
    name = args.worlds or worlds[0].name
    print(format_evaluation(rows[0]) if args.world else format_worlds(rows, overall))
    result = rows[0] if args.world else {**overall, "worlds": rows}
    out = Path(args.out) if args.out else _default_evaluation_dir(Path(model.source), name)
    out.mkdir(parents=True, exist_ok=True)
    (out / "evaluation.json").write_text(json.dumps(result, indent=2) + "\n")
    for world, row in zip(worlds, rows):
        trials_for_plot = [{"goal_index": t.goal_index, "outcome": t.outcome, "path": t.path} for t in trials_of[world.name]]
        png = out / ("trajectories.png" if args.world else f"trajectories_{world.name}.png")
        plot_trajectories(world, world.evaluation_goals, trials_for_plot, png, task.goal_radius,
                          title=f"{model.algorithm.upper()} on {world.name}: {100 * row['success_rate']:.0f} % success")
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=2) + "\n")
    print(f"wrote {out / 'evaluation.json'} and the trajectory plots in {out}")
    return 0


def _default_evaluation_dir(model_path: Path, world: str) -> Path:
    """artifacts/evaluate/MODEL_WORLD, MODEL being the file's stem or, for a run's model.pt, the run's name."""
    name = model_path.parent.name if model_path.name == "model.pt" else model_path.stem
    return Path("artifacts/evaluate") / f"{name}_{world}"


def plot_command(args: argparse.Namespace) -> int:
    from agent.metrics import read_metrics
    from agent.plots import plot_training
    from agent.run_files import METRICS
    from agent.train import load_run_config

    runs = []
    for run in args.runs:
        config = load_run_config(Path(run))
        runs.append((f"{config.algo.upper()} ({Path(run).name})", read_metrics(Path(run) / METRICS)))
    out = Path(args.out) if args.out else Path(args.runs[0]) / "training_curve.png"
    plot_training(runs, out, title=args.title or " vs ".join(label for label, _ in runs))
    print(f"wrote {out}")
    return 0
