"""The ``arena`` command: one entry point, subcommands contributed by each package's ``cli.register``."""

from __future__ import annotations

import argparse
import importlib
import logging
import sys

from arena import __version__

# Each module exposes register(subparsers); order is the order of `arena --help`.
COMMAND_MODULES = ["arena.demo", "arena.reproduce", "arena.study", "arena.orchestrate", "sim.cli", "sim.worlds_cli", "agent.cli",
                   "tracker.cli",
                   "evaluation.cli", "viewer.cli", "arena.health"]


def build_parser() -> argparse.ArgumentParser:
    description = __doc__.split(":", 1)[0] + ": navigation trials of DQN/DDQN TurtleBot3 policies."
    parser = argparse.ArgumentParser(prog="arena", description=description)
    parser.add_argument("--version", action="version", version=f"arena {__version__}")
    parser.add_argument("-v", "--verbose", action="count", default=0, help="more log output (-vv for debug)")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=(logging.WARNING, logging.INFO, logging.DEBUG)[min(args.verbose, 2)],
                        format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        return 130
    except (ValueError, FileNotFoundError, ConnectionError) as exc:  # bad input: one clear line
        if args.verbose >= 2:
            raise
        print(f"arena {args.command}: error: {_one_line(exc)}", file=sys.stderr)
        return 2


def _one_line(exc: Exception) -> str:
    """A configuration's pydantic ValidationError (several lines, with links) as one line; others as they are."""
    from pydantic import ValidationError

    if isinstance(exc, ValidationError):
        from domain.config import error_line

        return error_line(exc)
    return str(exc)


if __name__ == "__main__":
    sys.exit(main())
