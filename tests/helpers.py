"""Plain helpers for the tests, imported as a module (``from helpers import ...``); the fixtures are in
conftest.py. The repository paths, the test API token, a free port, a shipped model, and the one polling wait."""

from __future__ import annotations

import socket
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import TypeVar

import pytest

REPO = Path(__file__).resolve().parent.parent
SHARED = REPO.parent / "shared"
PYTHON = sys.executable
TOKEN = "test-token-0123456789abcdef"  # the API token of every in-process test service (the `token` fixture)

T = TypeVar("T")


def free_port(host: str = "127.0.0.1") -> int:
    """A TCP port nobody listens on right now."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        return s.getsockname()[1]


def shipped_model(name: str) -> str:
    """The path of a shipped model, or skip the test with the reason."""
    from agent.model_file import shipped_models

    if name not in shipped_models():
        pytest.skip(f"the shipped model {name} is not in agent/models/ (train it with the command in BENCHMARKS.md)")
    return name


def wait_until(condition: Callable[[], T], timeout: float, what: str, *, period: float = 0.05,
               check: Callable[[], object] | None = None, detail: Callable[[], str] | None = None) -> T:
    """Poll ``condition`` every ``period`` s until it returns something truthy, and return that.

    ``check`` runs between polls and raises if something the wait depends on has died (a pipeline's
    ``check_alive``). When ``timeout`` s pass, fail with an AssertionError naming ``what``, followed by
    ``detail()`` where given (the state at that moment)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = condition()
        if value:
            return value
        if check is not None:
            check()
        time.sleep(period)
    message = f"timed out after {timeout:.0f} s waiting for {what}"
    raise AssertionError(f"{message}; {detail()}" if detail is not None else message)
