"""Command-line options shared by every process that joins the Zenoh network."""

from __future__ import annotations

import argparse
import os

from wire import secure
from wire.session import ZenohOptions


def add_zenoh_args(parser: argparse.ArgumentParser) -> None:
    g = parser.add_argument_group("zenoh", "how to join the Zenoh network (default: embedded peers on 127.0.0.1)")
    g.add_argument("--connect", action="append", default=[], metavar="ENDPOINT",
                   help="connect to a Zenoh router, e.g. tcp/192.168.1.10:7447 (repeatable; implies client mode)")
    g.add_argument("--listen", action="append", default=[], metavar="ENDPOINT", help="listen on this endpoint (repeatable)")
    g.add_argument("--mode", choices=["peer", "client", "router"], help="Zenoh mode (default: peer, or client with --connect)")
    g.add_argument("--zenoh-config", metavar="FILE", help="a Zenoh JSON5 config file (access control, TLS, ...)")
    g.add_argument("--secure", action="store_true",
                   help="join the secure embedded network: a local router (arena router --secure) with a password per "
                        "role and access control, instead of the open loopback mesh any local process may join")
    g.add_argument("--secure-dir", metavar="DIR",
                   help="where --secure keeps the roles' passwords (default: $ARENA_DATA_DIR/zenoh-secure, ./data/zenoh-secure)")


def zenoh_options(args: argparse.Namespace) -> ZenohOptions:
    """The options of ``add_zenoh_args``'s flags; on the secure network the role is the command's
    (``wire.secure.COMMAND_ROLES``)."""
    if args.secure_dir and not args.secure:
        raise ValueError("--secure-dir: only with --secure")
    return ZenohOptions(mode=args.mode, connect=list(args.connect), listen=list(args.listen), config_file=args.zenoh_config,
                        secure=str(args.secure_dir or secure.default_dir()) if args.secure else None,
                        role=secure.COMMAND_ROLES.get(getattr(args, "command", None), "viewer"))


def zenoh_argv(opts: ZenohOptions) -> list[str]:
    """The CLI flags that reproduce ``opts`` (for launching child processes)."""
    argv: list[str] = []
    for ep in opts.connect:
        argv += ["--connect", ep]
    for ep in opts.listen:
        argv += ["--listen", ep]
    if opts.mode:
        argv += ["--mode", opts.mode]
    if opts.config_file:
        argv += ["--zenoh-config", opts.config_file]
    if opts.secure:
        argv += ["--secure", "--secure-dir", os.path.abspath(opts.secure)]
    return argv
