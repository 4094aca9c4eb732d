"""``arena foxglove``: the live data served to the Foxglove app (``viewer/bridge.py``); ``--write-layout`` writes
the matching layout file (``viewer/layout.py``)."""

from __future__ import annotations

import argparse
import math
from pathlib import Path

from wire.options import add_zenoh_args

DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 8765  # Foxglove's own default for a WebSocket connection


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "foxglove", help="serve the live data to Foxglove (WebSocket, Foxglove's own schemas)",
        description="Serve the arena's live data (camera, tracked and odometry poses, scans, goals, trajectories, "
                    "trial state, the world) through the Foxglove SDK's WebSocket server, in Foxglove's own schemas: "
                    "in Foxglove, Open connection > Foxglove WebSocket > ws://127.0.0.1:8765. Listens on Zenoh "
                    "only; binds 127.0.0.1 unless told otherwise.")
    p.add_argument("--host", default=DEFAULT_HOST, help=f"address to bind (default: {DEFAULT_HOST}, this machine only)")
    p.add_argument("--port", type=int, default=DEFAULT_PORT, help=f"WebSocket port (default: {DEFAULT_PORT}; 0: any free)")
    p.add_argument("--namespace", action="append", metavar="NS",
                   help="a robot to serve (repeatable; default: every robot seen, up to 32)")
    p.add_argument("--world", help="the world whose walls and cylinders to draw (a shipped name or a YAML file)")
    p.add_argument("--service", metavar="URL",
                   help="the evaluation service (e.g. http://127.0.0.1:8000): draw the world of each trial's session, "
                        "as it reads it (replaces --world from the first trial on)")
    p.add_argument("--token-file", type=Path, metavar="FILE",
                   help="the service's API token file, for a service on another machine (reading is open on loopback)")
    p.add_argument("--pose", choices=["tracker", "odom"], default="tracker",
                   help="the pose that places each robot in map (its /tf and trajectory; default: tracker, as "
                        "arena serve decides trials)")
    p.add_argument("--camera-fps", type=float, default=10.0, metavar="FPS",
                   help="camera frames per second sent to Foxglove (default: 10; 0: every frame)")
    p.add_argument("--write-layout", type=Path, metavar="FILE",
                   help="write the Foxglove layout for these namespaces (default: tb3_1) to FILE and exit")
    add_zenoh_args(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from wire import keys

    namespaces = [keys.check_namespace(ns) for ns in args.namespace] if args.namespace else None
    if args.write_layout:
        from viewer.layout import layout_json

        args.write_layout.write_text(layout_json(namespaces or ["tb3_1"]))
        print(f"wrote {args.write_layout}")
        return 0
    if not 0 <= args.port < 65536:
        raise ValueError(f"--port must be 0-65535, got {args.port}")
    if not (math.isfinite(args.camera_fps) and args.camera_fps >= 0):
        raise ValueError(f"--camera-fps must be 0 (every frame) or more, got {args.camera_fps}")
    import foxglove

    from domain.world import load_world
    from viewer.bridge import Bridge
    from wire.lifecycle import Shutdown
    from wire.options import zenoh_options
    from wire.session import open_session

    if args.token_file and not args.service:
        raise ValueError("--token-file: only with --service")
    world = load_world(args.world) if args.world else None
    shutdown = Shutdown()
    context = foxglove.Context()
    session = open_session(zenoh_options(args))
    try:
        bridge = Bridge(session, context, namespaces, args.pose, world, args.camera_fps, service=args.service,
                        token=args.token_file.read_text().strip() if args.token_file else None)
        try:
            server = foxglove.start_server(name="arena", host=args.host, port=args.port, context=context,
                                           server_listener=bridge)
        except RuntimeError as exc:  # the SDK's FoxgloveError: a port in use, an unknown address
            raise ConnectionError(f"cannot serve Foxglove on {args.host}:{args.port}: {exc}") from None
        bridge.start()
        following = ", ".join(ns or "/" for ns in namespaces) if namespaces else "every robot seen"
        print(f"arena foxglove: ws://{args.host}:{server.port} serving {following} (pose from {args.pose}); ready",
              flush=True)
        try:
            shutdown.wait()
        finally:
            bridge.close()
            server.stop()
    finally:
        session.close()
    return 0
