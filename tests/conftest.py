"""Fixtures shared by every test: an isolated Zenoh port range per test, the API token, the evaluation store,
and the float state put back after each test; web_stack.py's fixtures (stack, browser, page) are registered as
a plugin. Plain helpers (paths, TOKEN, free_port, shipped_model, wait_until) are in helpers.py: no test
imports conftest."""

from __future__ import annotations

import os
import random
import sys

import pytest
from helpers import TOKEN

pytest_plugins = ["web_stack"]


@pytest.fixture
def zenoh_ports(monkeypatch) -> int:
    """Move this test's embedded Zenoh mesh to its own port range so tests never hear each other.

    Child processes inherit the setting through the environment."""
    base = random.Random(os.getpid() * 7919 + random.randrange(1 << 30)).randrange(20000, 40000, 20)
    monkeypatch.setenv("ARENA_ZENOH_PORT", str(base))
    return base


@pytest.fixture(scope="session")
def token() -> str:
    """The API token the in-process test services are configured with and their clients send."""
    return TOKEN


@pytest.fixture
def db_url(tmp_path) -> str:
    """The database of the ``store`` fixture: a SQLite file in the test's temp dir. A module overrides this
    fixture to run its store tests on other backends (test_eval_store: PostgreSQL too)."""
    return f"sqlite:///{tmp_path / 'arena.db'}"


@pytest.fixture
def store(db_url):
    """An evaluation store on ``db_url``, closed after the test."""
    from evaluation.store import Store

    s = Store.open(db_url)
    yield s
    s.close()


@pytest.fixture(autouse=True)
def _restore_float_state():
    """Training flushes denormals for speed (torch.set_flush_denormal), a process-wide CPU flag that breaks
    Hypothesis' float generation in later tests of the same run: put it back after every test."""
    yield
    torch = sys.modules.get("torch")
    if torch is not None:
        torch.set_flush_denormal(False)
