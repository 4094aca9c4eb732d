"""``arena sim ...``: the virtual robot and the simulated overhead camera as processes."""

from __future__ import annotations

import argparse

from wire.options import add_zenoh_args


def _pose(text: str) -> tuple[float, float, float]:
    try:
        parts = [float(p) for p in text.split(",")]
    except ValueError:
        parts = []
    if len(parts) != 3:
        raise argparse.ArgumentTypeError(f"expected X,Y,YAW (metres, metres, radians), got {text!r}")
    return parts[0], parts[1], parts[2]


def _robot_marker(text: str) -> tuple[str, int]:
    """``ID=NAMESPACE`` (the tracker's --robot form) -> (namespace, marker id)."""
    marker, _, ns = text.partition("=")
    try:
        return ns, int(marker)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected MARKER_ID=NAMESPACE, e.g. 0=tb3_1, got {text!r}") from None


def _add_camera_args(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("camera")
    g.add_argument("--fps", type=float, default=30.0, help="camera frames per simulated second (default 30)")
    g.add_argument("--resolution", default="1280x720", help="WIDTHxHEIGHT (default 1280x720)")
    g.add_argument("--camera-info", metavar="YAML",
                   help="camera intrinsics (ROS camera_info YAML); default: a wide-angle lens that fits the arena")
    g.add_argument("--jpeg-quality", type=int, default=90, help="JPEG quality 1-100 (default 90)")
    g.add_argument("--write-camera-info", metavar="YAML", help="write the camera model in use to this file (for the tracker)")


def register(sub: argparse._SubParsersAction) -> None:
    sim = sub.add_parser("sim", help="simulated robot and camera (stand-ins for a TurtleBot3 and an overhead camera)")
    ssub = sim.add_subparsers(dest="sim_command", metavar="SIM_COMMAND", required=True)

    r = ssub.add_parser("robot", help="a virtual TurtleBot3 Burger over Zenoh (cmd_vel in; scan, odom, frames out)",
                        description="Behaves like a TurtleBot3 with a Zenoh bridge: subscribes cmd_vel, publishes "
                                    "scan (5 Hz, 360 beams), odom (30 Hz, wheel odometry that drifts) and the "
                                    "ground truth on arena/NS/sim/truth; stops after 0.5 s without commands and on "
                                    "collision; reset via the arena/NS/sim/reset queryable. Sensor and actuation "
                                    "are the realistic models (LDS-01 noise, dropouts, mount and sweep; firmware "
                                    "clamp, acceleration limit, motor noise, command latency) unless --ideal.")
    r.add_argument("--world", default="stage2", help="shipped world name or YAML path (default stage2)")
    r.add_argument("--namespace", default="", help="robot namespace, e.g. tb3_1 (default: none)")
    r.add_argument("--camera", action="store_true", help="also act as the overhead camera, publishing JPEG frames")
    r.add_argument("--marker-id", type=int, default=0, help="id of the ArUco marker on the robot (default 0)")
    r.add_argument("--speed", type=float, default=1.0, help="simulation speed factor vs. real time (default 1.0)")
    r.add_argument("--spawn", type=_pose, help="start pose X,Y,YAW (default: the world's spawn)")
    r.add_argument("--seed", type=int, default=0,
                   help="seed for sensor, motor and odometry noise and (with the namespace) the wheels' odometry scale errors"
                        " (default 0)")
    m = r.add_argument_group("sensor and actuation models (default: realistic)")
    m.add_argument("--ideal", action="store_true",
                   help="the paper's simulator: exact scanner at the robot centre (0.01 m noise, no return = 3.5), "
                        "commands applied as sent, exact odometry")
    m.add_argument("--lidar-driver", choices=["lds01", "rep117"], default=None,
                   help="how a beam without a return is published: lds01 = 0.0 (hls_lfcd_lds_driver, the default), "
                        "rep117 = inf")
    m.add_argument("--latency", type=float, default=None, metavar="S",
                   help="seconds from a command's arrival to its taking effect, 0-1 (default 0.05; 0 with --ideal)")
    m.add_argument("--odom-scale-error", type=float, default=None, metavar="FRAC",
                   help="max relative error of each wheel's odometry travel, drawn per robot (default 0.01)")
    m.add_argument("--odom-slip", type=float, default=None, metavar="FRAC",
                   help="std of each wheel's relative travel error per 1/30 s tick (default 0.02)")
    b = r.add_argument_group("battery (sensor_msgs/BatteryState on battery_state, 5 Hz; model: sim/battery.py)")
    b.add_argument("--battery-drain", type=float, default=1.0, metavar="F",
                   help="drain the 3S Li-Po F times faster than the real 1.8 Ah pack (default 1; 0: never; tests use "
                        "a few hundred to reach the service's battery thresholds within seconds)")
    b.add_argument("--battery-charge", type=float, default=1.0, metavar="FRAC",
                   help="state of charge at start, 0-1 (default 1: full, 12.55 V at rest)")
    _add_camera_args(r)
    add_zenoh_args(r)
    r.set_defaults(func=_run_robot)

    c = ssub.add_parser("camera", help="a simulated overhead camera rendering robots where they truly are",
                        description="Renders every listed robot (from its ground truth on arena/NS/sim/truth, "
                                    "not its drifting odom) into one camera and publishes the frames, so one "
                                    "tracker can follow several robots.")
    c.add_argument("--world", default="stage2", help="shipped world name or YAML path (default stage2)")
    c.add_argument("--robot", type=_robot_marker, action="append", required=True, metavar="ID=NAMESPACE",
                   help="a robot's marker id and namespace (repeatable, as the tracker's --robot),"
                        " e.g. --robot 0=tb3_1 --robot 1=tb3_2")
    c.add_argument("--speed", type=float, default=1.0, help="simulation speed factor (match the robots')")
    c.add_argument("--seed", type=int, default=0)
    _add_camera_args(c)
    add_zenoh_args(c)
    c.set_defaults(func=_run_camera)


def _run_robot(args: argparse.Namespace) -> int:
    from sim.launch import run_robot

    return run_robot(args)


def _run_camera(args: argparse.Namespace) -> int:
    from sim.launch import run_camera

    return run_camera(args)
