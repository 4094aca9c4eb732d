"""``arena serve``: the evaluation service (HTTP API, dashboard, trial runner) under uvicorn."""

from __future__ import annotations

import argparse
import logging
from pathlib import Path

from evaluation.runner_options import add_runner_args
from evaluation.settings import DEFAULT_HOST, DEFAULT_PORT
from wire.options import add_zenoh_args


def register(subparsers) -> None:
    p = subparsers.add_parser("serve", help="run the evaluation service (HTTP API, dashboard, trial runner)",
                              description="Serve the evaluation API (OpenAPI docs at /docs) and dashboard; drive "
                                          "trials over Zenoh. Binds 127.0.0.1 unless told otherwise.")
    p.add_argument("--host", default=DEFAULT_HOST, help=f"address to bind (default: {DEFAULT_HOST}, this machine only)")
    p.add_argument("--allowed-host", action="append", default=[], metavar="NAME",
                   help="a Host name clients may use besides IP literals, localhost and this machine's name "
                        "(repeatable; '*.example.org' patterns; '*': any, e.g. behind a reverse proxy); other "
                        "names get 400, so a DNS-rebinding page cannot read the API")
    p.add_argument("--port", type=int, default=DEFAULT_PORT, help=f"TCP port (default: {DEFAULT_PORT})")
    p.add_argument("--db", metavar="URL", help="database URL (default: sqlite:///DATA_DIR/arena.db; "
                                               "PostgreSQL: postgresql+psycopg://user:pass@host/db)")
    p.add_argument("--data-dir", type=Path, help="where the SQLite file and token live (default: $ARENA_DATA_DIR or ./data)")
    p.add_argument("--token-file", type=Path, help="API token file (default: DATA_DIR/token; created mode 600 if missing)")
    p.add_argument("--worlds-dir", type=Path, help="extra world YAML files sessions may name (by file stem)")
    p.add_argument("--no-runner", action="store_true", help="serve stored data only: no trials can be started")
    add_runner_args(p)
    add_zenoh_args(p)
    p.set_defaults(func=serve)

    s = subparsers.add_parser("stop", help="emergency stop: halt a robot (or all) now, abort its trial, pause its sessions",
                              description="Asks the evaluation service to stop the robot (zero velocity from the "
                                          "service itself, even if the agent hangs), abort its running trial "
                                          "(emergency_stop) and pause its sessions until an operator resumes them. "
                                          "If the service is unreachable, publishes zero velocity directly over "
                                          "Zenoh (not recorded; exit 1).")
    s.add_argument("--namespace", metavar="NS", help="the robot to stop, e.g. tb3_1 (default: every robot)")
    s.add_argument("--url", default=f"http://{DEFAULT_HOST}:{DEFAULT_PORT}",
                   help=f"the evaluation service (default: http://{DEFAULT_HOST}:{DEFAULT_PORT})")
    s.add_argument("--data-dir", type=Path, help="the service's data dir, for its token (default: $ARENA_DATA_DIR or ./data)")
    s.add_argument("--token-file", type=Path, help="API token file (default: DATA_DIR/token)")
    s.add_argument("--operator", default="arena stop", help="who stops (kept in the event log)")
    s.add_argument("--reason", default="", help="why (kept in the event log)")
    s.add_argument("--timeout", type=float, default=2.0, metavar="S",
                   help="seconds to wait for the service before stopping directly (default: 2)")
    s.add_argument("--no-direct", action="store_true",
                   help="if the service is unreachable, fail (exit 2) instead of publishing zero velocity over Zenoh")
    add_zenoh_args(s)
    s.set_defaults(func=_stop)


def _stop(args: argparse.Namespace) -> int:
    from evaluation.stop_command import run_stop

    return run_stop(args)


def _runner_factory(args: argparse.Namespace):
    """What creates the trial runner at start-up (its Zenoh session), or None with --no-runner. The runner's
    and the wire's flags are checked here, before the service starts."""
    if args.no_runner:
        return None
    from evaluation.runner import create_runner
    from evaluation.runner_options import runner_config
    from wire.options import zenoh_options

    options, config = zenoh_options(args), runner_config(args)
    return lambda store, settings: create_runner(store, options, settings, config)


class _StartupReported(logging.Filter):
    """Drops uvicorn's copy of a start-up error: ``serve`` raises the error itself, which ``arena`` reports in
    one line (``-vv``: with its traceback)."""

    def __init__(self, app) -> None:
        super().__init__()
        self.app = app

    def filter(self, record: logging.LogRecord) -> bool:
        return record.levelno < logging.ERROR or getattr(self.app.state, "startup_error", None) is None


def serve(args: argparse.Namespace) -> int:
    import uvicorn

    from evaluation.app import app_factory
    from evaluation.connection_guard import server_config
    from evaluation.http_guard import host_names
    from evaluation.settings import Settings

    if not 0 < args.port < 65536:
        raise ValueError(f"--port must be 1-65535, got {args.port}")
    given = {"data_dir": args.data_dir, "db_url": args.db, "token_file": args.token_file, "worlds_dir": args.worlds_dir}
    settings = Settings(allowed_hosts=host_names(args.host, args.allowed_host),
                        **{name: value for name, value in given.items() if value is not None})

    def announce(store) -> None:
        print(f"arena serve: http://{args.host}:{args.port}/ (API docs at /docs), database "
              f"{store.engine.url.render_as_string(hide_password=True)}", flush=True)

    app = app_factory(settings, make_runner=_runner_factory(args), announce=announce)
    server = uvicorn.Server(server_config(app, settings, args.host, args.port, log_level="warning", lifespan="on"))
    reported = _StartupReported(app)
    logging.getLogger("uvicorn.error").addFilter(reported)
    try:
        server.run()
    finally:
        logging.getLogger("uvicorn.error").removeFilter(reported)
    if getattr(app.state, "startup_error", None) is not None:
        raise app.state.startup_error
    return 0
