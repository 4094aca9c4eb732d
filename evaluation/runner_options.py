"""The ``arena serve`` options of the trial runner. Kept free of heavy imports so ``arena --help`` stays fast;
an option left out keeps :class:`evaluation.runner_config.RunnerConfig`'s default."""

from __future__ import annotations

import argparse


def add_runner_args(parser: argparse.ArgumentParser) -> None:
    g = parser.add_argument_group("trials", "how the trial runner drives and judges trials")
    g.add_argument("--sim", action="store_true",
                   help="virtual robots: reset each to its spawn (with jitter) before a trial and run whole "
                        "sessions unattended; without it an operator confirms the robot is back at the start")
    g.add_argument("--pose", choices=["tracker", "odom"], default="tracker",
                   help="the pose that decides the outcome (default: tracker; odom: the virtual robot's exact "
                        "pose); the other is stored as a second trajectory source when present")
    g.add_argument("--trial-timeout", type=float, metavar="S",
                   help="seconds of robot time before a trial times out (default: 100 = 500 steps of 0.2 s)")
    g.add_argument("--footprint-margin", type=float, metavar="M",
                   help="a collision when the robot's footprint (0.105 m disk) plus this margin for the pose's "
                        "error touches the world's walls or obstacles (default: 0.01 m)")
    g.add_argument("--stall-time", type=float, metavar="S",
                   help="a collision when forward motion is commanded this many seconds of robot time while the "
                        "pose moves less than 0.03 m (default: 1.0)")
    g.add_argument("--jitter", type=float, nargs=2, metavar=("M", "RAD"),
                   help="with --sim: spread of the reset pose around the spawn (default: 0.05 m 0.1 rad)")
    g.add_argument("--seed", type=int, help="with --sim: seed of the reset jitter (default: 0)")
    g.add_argument("--robot", action="append", metavar="NS", dest="robots",
                   help="also follow this robot namespace (repeatable); the sessions' namespaces and the default "
                        "'' are always followed, any other robot's messages are dropped")
    g.add_argument("--live-rate", type=float, metavar="HZ",
                   help="most live-stream events per robot per client and second (default: 15)")
    g.add_argument("--camera", metavar="NAME",
                   help="the overhead camera whose frames the trials record and the live view shows: "
                        "NAME/camera/image_raw/compressed (default: none, camera/image_raw/compressed, the "
                        "simulator's and `arena tracker run --source zenoh`'s)")
    g.add_argument("--record-camera", type=camera_rate, metavar="off|RATE",
                   help="camera frames per second each trial stores (JPEG as received; default: 10); off: none")
    g.add_argument("--camera-cap-mb", type=float, metavar="MB",
                   help="most MB of camera frames one trial stores; a trial reaching it logs a camera_cap_reached "
                        "event and stores no more (default: 200)")


def camera_rate(text: str) -> float:
    """``--record-camera``: 'off' (0.0, stored as None) or frames per second."""
    if text.strip().lower() == "off":
        return 0.0
    try:
        rate = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected off or frames per second, got {text!r}") from None
    if not 0 < rate <= 60:
        raise argparse.ArgumentTypeError(f"expected off or 0 < RATE <= 60 frames per second, got {text!r}")
    return rate


def runner_config(args: argparse.Namespace):
    """The :class:`evaluation.runner_config.RunnerConfig` the options ask for."""
    from evaluation.outcomes import TrialRules
    from evaluation.runner_config import RunnerConfig

    rules = {"timeout": args.trial_timeout, "footprint_margin": args.footprint_margin, "stall_time": args.stall_time}
    rules = {k: v for k, v in rules.items() if v is not None}
    given = {"jitter": tuple(args.jitter) if args.jitter else None, "seed": args.seed, "live_rate": args.live_rate,
             "rules": TrialRules(**rules) if rules else None,
             "robots": tuple(args.robots) if args.robots else None, "camera": args.camera,
             "record_camera": args.record_camera, "camera_cap_mb": args.camera_cap_mb}
    config = {k: v for k, v in given.items() if v is not None}
    if config.get("record_camera") == 0.0:
        config["record_camera"] = None  # off
    return RunnerConfig(sim=args.sim, pose_source=args.pose, **config)
