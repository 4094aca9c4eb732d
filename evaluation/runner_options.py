"""The ``arena serve`` options of the trial runner. Kept free of heavy imports so ``arena --help`` stays fast;
an option left out keeps :class:`evaluation.runner_config.RunnerConfig`'s default."""

from __future__ import annotations

import argparse
import math


def add_runner_args(parser: argparse.ArgumentParser) -> None:
    g = parser.add_argument_group("trials", "how the trial runner drives and judges trials")
    g.add_argument("--sim", action="store_true",
                   help="virtual robots: reset each to its spawn (with jitter) before a trial (unless --no-teleport) "
                        "and run whole sessions unattended; without it an operator confirms the robot is back at "
                        "the start (or, with --return-to-start, the robot drives back itself)")
    g.add_argument("--no-teleport", dest="teleport", action="store_false",
                   help="with --sim: don't reset the virtual robot; after each trial it drives back to the start "
                        "as a real robot does with --return-to-start (how that is tested)")
    g.add_argument("--return-to-start", action="store_true",
                   help="after each trial the robot drives itself back to the world's spawn (a route planned around "
                        "the obstacles, driven by its agent) and the session's next trial starts once the tracker "
                        "sees it there within --start-pose-tolerance: sessions run unattended. Guarded: it stops "
                        "and asks the operator when the robot is unseen for --pause-limit, leaves --return-margin, "
                        "nears an obstacle or takes longer than --return-timeout")
    g.add_argument("--return-controller", choices=["path", "policy"],
                   help="what drives back: path (default: a go-to-pose controller along the planned route) or "
                        "policy (the trained policy to the start, the controller for the last 0.25 m and the turn)")
    g.add_argument("--start-pose-tolerance", type=float, nargs=2, metavar=("M", "DEG"),
                   help="driven back, a trial starts only with the robot this close to the spawn and this turned "
                        "from its heading (default: 0.10 m 15 deg)")
    g.add_argument("--return-timeout", type=float, metavar="S",
                   help="seconds of robot time a drive back may take before it stops and asks (default: 60)")
    g.add_argument("--return-margin", type=float, metavar="M",
                   help="the robot's centre must stay this far inside the arena's bounds while driving back "
                        "(default: 0.10 m)")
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
    g.add_argument("--pause-limit", type=float, metavar="S",
                   help="a trial whose robot is unseen (no decisive pose for 0.5 s, or the tracker lost it) pauses: "
                        "the robot holds and the trial's clock stops until fresh poses come; it is interrupted only "
                        "after this many seconds of wall clock (default: 5)")
    g.add_argument("--jitter", type=float, nargs=2, metavar=("M", "RAD"),
                   help="with --sim: spread of the reset pose around the spawn (default: 0.05 m 0.1 rad)")
    g.add_argument("--seed", type=int, help="with --sim: seed of the reset jitter (default: 0)")
    g.add_argument("--robot", action="append", metavar="NS", dest="robots",
                   help="also follow this robot namespace (repeatable); the sessions' namespaces and the default "
                        "'' are always followed, any other robot's messages are dropped")
    g.add_argument("--live-rate", type=float, metavar="HZ",
                   help="most live-stream events per robot per client and second (default: 15)")
    g.add_argument("--battery-warn", type=float, metavar="V",
                   help="log a warning when the robot's battery (1 s mean of battery_state) falls under this "
                        "(default: 11.5 V, about 40 %% of a Burger's 3S Li-Po)")
    g.add_argument("--battery-pause", type=float, metavar="V",
                   help="pause the robot's sessions when its battery falls under this (default: 11.2 V, above "
                        "the 11.0 V at which the TurtleBot3 firmware cuts the motors)")
    g.add_argument("--estop-hold", type=float, metavar="S",
                   help="after an emergency stop, publish zero velocity on the robot's cmd_vel for this long "
                        "(default: 2 s), in case its agent hangs")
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
    from evaluation.battery import BatteryRules
    from evaluation.outcomes import TrialRules
    from evaluation.runner_config import RunnerConfig

    rules = {"timeout": args.trial_timeout, "footprint_margin": args.footprint_margin, "stall_time": args.stall_time}
    rules = {k: v for k, v in rules.items() if v is not None}
    given = {"jitter": tuple(args.jitter) if args.jitter else None, "seed": args.seed, "live_rate": args.live_rate,
             "pause_limit": args.pause_limit,
             "return_controller": args.return_controller, "return_timeout": args.return_timeout,
             "return_margin": args.return_margin,
             "start_position_tolerance": args.start_pose_tolerance[0] if args.start_pose_tolerance else None,
             "start_heading_tolerance": math.radians(args.start_pose_tolerance[1]) if args.start_pose_tolerance else None,
             "rules": TrialRules(**rules) if rules else None,
             "robots": tuple(args.robots) if args.robots else None, "estop_hold": args.estop_hold,
             "camera": args.camera, "record_camera": args.record_camera, "camera_cap_mb": args.camera_cap_mb}
    battery = {"warn_voltage": args.battery_warn, "pause_voltage": args.battery_pause}
    battery = {k: v for k, v in battery.items() if v is not None}
    if battery:
        given["battery"] = BatteryRules(**battery)
    if not args.teleport and not args.sim:
        raise ValueError("--no-teleport needs --sim (a real robot is never teleported; see --return-to-start)")
    config = {k: v for k, v in given.items() if v is not None}
    if config.get("record_camera") == 0.0:
        config["record_camera"] = None  # off
    return RunnerConfig(sim=args.sim, pose_source=args.pose, teleport=args.teleport,
                        return_to_start=args.return_to_start, **config)
