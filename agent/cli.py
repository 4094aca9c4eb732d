"""``arena train``, ``arena evaluate``, ``arena plot`` and ``arena agent run``."""

from __future__ import annotations

import argparse

from wire.options import add_zenoh_args


class AppendModel(argparse.Action):
    """``--model`` given once is ``args.model`` as it always was; every one given (in order) is also in
    ``args.models``, the first of them staying ``args.model``."""

    def __call__(self, parser, namespace, values, option_string=None) -> None:
        namespace.models = [*(getattr(namespace, "models", None) or []), values]
        if len(namespace.models) == 1:
            namespace.model = values


def register(sub: argparse._SubParsersAction) -> None:
    t = sub.add_parser("train", help="train a DQN or DDQN policy in the batched simulator",
                       description="Train a Q-network on a world; writes episodes.csv, checkpoints, model.pt and "
                                   "training_curve.png into --out. Ctrl-C checkpoints and stops; --resume continues.")
    t.add_argument("--algo", choices=["dqn", "ddqn"], help="algorithm (required unless --resume)")
    t.add_argument("--world", help="shipped world name or YAML path (required unless --resume or --preset general, "
                                   "which trains in generated arenas)")
    t.add_argument("--episodes", type=int, help="episodes to train (default: the preset's for the world; "
                                                "with --resume: a new, larger total)")
    t.add_argument("--seed", type=int, default=1, help="seed of the run (default 1)")
    t.add_argument("--preset", choices=["fast", "paper", "released", "general"], default="fast",
                   help="fast: the tuned default; paper: the paper's setup; released: the released code's network "
                        "and task rules; general: generated arenas with the realistic, randomised sensor and "
                        "actuation models, for arenas the policy never saw (default fast)")
    t.add_argument("--out", required=True, metavar="DIR", help="run directory, e.g. runs/ddqn_stage2")
    t.add_argument("--resume", action="store_true", help="continue the run in --out from its last checkpoint")
    t.add_argument("--no-progress", action="store_true", help="no progress bar")
    t.set_defaults(func=_train)

    e = sub.add_parser("evaluate", help="evaluate a model with the paper's protocol (Table I, Fig. 5)",
                       description="Runs each of the world's evaluation goals --trials times from the jittered "
                                   "spawn and prints a Table-I row; writes evaluation.json and trajectories.png. "
                                   "By default under the realistic LDS-01 and actuation models (--ideal: the "
                                   "paper's ideal simulator) with starts jittered by +-0.25 m and +-30 deg.")
    e.add_argument("--model", required=True, help="model file, run directory or shipped name (e.g. ddqn_stage2)")
    where = e.add_mutually_exclusive_group(required=True)
    where.add_argument("--world", help="shipped world name or YAML path")
    where.add_argument("--worlds", metavar="SET",
                       help="several worlds, reported per world and overall: 'held-out' (the 20 committed generated "
                            "worlds plus stage1-4), 'validation' (20 generated arenas for choosing a training "
                            "snapshot), 'stages' (stage1-3), or comma-separated names or paths")
    e.add_argument("--trials", type=int, default=25, help="trials per evaluation goal (default 25)")
    e.add_argument("--epsilon", type=float, default=0.0,
                   help="exploration during evaluation (default 0; 0.1 is the released code's test protocol)")
    e.add_argument("--seed", type=int, default=0, help="seed of the spawn jitter and exploration (default 0)")
    e.add_argument("--jitter", nargs=2, type=float, metavar=("METRES", "DEGREES"), default=[0.25, 30.0],
                   help="uniform start jitter, +- metres and +- degrees (default 0.25 30; the earlier 0.05 5.7 made "
                        "the trials of a goal near duplicates)")
    e.add_argument("--ideal", action="store_true", help="the paper's ideal sensor and actuation instead of the "
                                                        "realistic LDS-01 and Burger models")
    e.add_argument("--latency", type=float, metavar="S", help="command latency in seconds (default 0.05; realistic only)")
    e.add_argument("--dropout", type=float, metavar="P", help="per-beam no-return probability (default 0.01)")
    e.add_argument("--noise", type=float, default=1.0, metavar="X", help="range noise multiplier (default 1)")
    e.add_argument("--out", metavar="DIR", help="where evaluation.json and trajectories.png go "
                                                "(default artifacts/evaluate/MODEL_WORLD)")
    e.add_argument("--json", metavar="FILE", help="also write the row as JSON to FILE (for scripts)")
    e.set_defaults(func=_evaluate)

    p = sub.add_parser("plot", help="training curves of one or more runs (the paper's Fig. 4)",
                       description="Reward and success per episode; several runs (e.g. DQN and DDQN) are overlaid.")
    p.add_argument("runs", nargs="+", metavar="RUN_DIR", help="training run directories")
    p.add_argument("--out", metavar="PNG", help="output file (default: RUN_DIR/training_curve.png of the first run)")
    p.add_argument("--title", default="", help="figure title")
    p.set_defaults(func=_plot)

    s = sub.add_parser("select", help="choose the best training snapshot on the validation arenas",
                       description="Evaluates every snapshot of a run (snapshots/model_EPISODES.pt) on the validation "
                                   "arenas (never trained on, not the held-out test set) under the realistic models, "
                                   "prints their success and copies the best to --out.")
    s.add_argument("run", metavar="RUN_DIR", help="training run directory with snapshots/")
    s.add_argument("--worlds", default="validation", help="world set to choose on (default validation)")
    s.add_argument("--trials", type=int, default=3, help="trials per goal and world (default 3)")
    s.add_argument("--from-episode", type=int, default=0, help="only snapshots from this episode on (default 0)")
    s.add_argument("--processes", type=int, help="worker processes (default: all cores)")
    s.add_argument("--out", metavar="FILE", help="copy the best snapshot here (e.g. agent/models/ddqn_general.pt)")
    s.set_defaults(func=_select)

    a = sub.add_parser("agent", help="the live policy node")
    asub = a.add_subparsers(dest="agent_command", metavar="AGENT_COMMAND", required=True)
    r = asub.add_parser("run", help="drive a robot over Zenoh with a trained model",
                        description="Subscribes scan, pose and goal_pose; publishes one cmd_vel per scan. Holds "
                                    "(zero Twist) on a stale scan (> 0.5 s) or pose (> 0.3 s), no goal, goal reached, "
                                    "tracker lost, and on exit.")
    r.add_argument("--model", required=True, action=AppendModel,
                   help="model file, run directory or shipped name (e.g. ddqn_stage2); repeat it to hold several "
                        "(e.g. --model dqn_general --model ddqn_general): the first drives until the evaluation "
                        "service selects another by this name for a trial of a session of several models")
    r.add_argument("--namespace", default="", help="robot namespace, e.g. tb3_1 (default: none)")
    r.add_argument("--pose", choices=["tracker", "odom"], default="tracker",
                   help="pose source: the overhead tracker's tracked_pose, or odom (simulation) (default tracker)")
    r.add_argument("--max-age", type=float, default=0.5, help="hold when the scan is older than this, s (default 0.5)")
    r.add_argument("--pose-max-age", type=float, default=0.3,
                   help="hold when the pose is older than this, s (default 0.3: the tracker publishes at the camera's "
                        "30 Hz, so a stalled tracker stops the robot within about 0.35 s)")
    r.add_argument("--world", help="the arena it drives in (shipped name or YAML): goals outside its bounds are "
                                   "refused (default: any goal within 100 m of the origin)")
    add_zenoh_args(r)
    r.set_defaults(func=_agent_run)


def _train(args: argparse.Namespace) -> int:
    from agent.cli_handlers import train_command

    return train_command(args)


def _evaluate(args: argparse.Namespace) -> int:
    from agent.cli_handlers import evaluate_command

    return evaluate_command(args)


def _select(args: argparse.Namespace) -> int:
    from agent.select import select_command

    return select_command(args)


def _plot(args: argparse.Namespace) -> int:
    from agent.cli_handlers import plot_command

    return plot_command(args)


def _agent_run(args: argparse.Namespace) -> int:
    from agent.live_node import run_agent

    return run_agent(args)
