"""arena: real-world navigation trials of learned TurtleBot3 policies, and their training without Gazebo.

This package is the command line (``arena``): the process orchestration, demo, reproduction and health
commands, and the entry point that gathers every package's subcommands. Nothing else imports it; the
version lives in :mod:`domain` and is re-exported here as ``arena.__version__``.
"""

from domain import __version__

__all__ = ["__version__"]
