"""Commands that run several parts together: ``arena router`` (and, with the end-to-end work, ``demo`` and
``reproduce``)."""

from __future__ import annotations

import argparse

from wire.options import add_zenoh_args


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("router", help="run a Zenoh router for a multi-host setup (default: tcp/127.0.0.1:7447)",
                       description="A Zenoh router: every other process joins it with --connect tcp/HOST:7447. "
                                   "Binds 127.0.0.1 unless --listen says otherwise (e.g. --listen tcp/0.0.0.0:7447). "
                                   "With --secure: the secure embedded network's router on 127.0.0.1 (the first "
                                   "embedded port, ARENA_ZENOH_PORT or 7450), which the parts started with --secure join "
                                   "with their role's password; it makes the passwords on first start.")
    add_zenoh_args(p)
    p.set_defaults(func=run_router)


def run_router(args: argparse.Namespace) -> int:
    from wire.lifecycle import Shutdown
    from wire.options import zenoh_options
    from wire.session import ROUTER_PORT, open_session, secure_endpoint

    opts = zenoh_options(args)
    opts.mode = "router"
    shutdown = Shutdown()
    session = open_session(opts)
    endpoints = [secure_endpoint()] if opts.secure else opts.listen or [f"tcp/127.0.0.1:{ROUTER_PORT}"]
    secured = f" (secure: access control by role, passwords in {opts.secure})" if opts.secure else ""
    print(f"zenoh router {session.zid()} listening on {', '.join(endpoints)}{secured}; Ctrl-C to stop", flush=True)
    shutdown.wait()
    session.close()
    return 0
