"""Fixtures shared by every test: an isolated Zenoh port range per test, and the float state put back after
each test. Plain helpers (paths, free_port, shipped_model, wait_until) are in helpers.py: no test imports
conftest."""

from __future__ import annotations

import os
import random
import sys

import pytest


@pytest.fixture
def zenoh_ports(monkeypatch) -> int:
    """Move this test's embedded Zenoh mesh to its own port range so tests never hear each other.

    Child processes inherit the setting through the environment."""
    base = random.Random(os.getpid() * 7919 + random.randrange(1 << 30)).randrange(20000, 40000, 20)
    monkeypatch.setenv("ARENA_ZENOH_PORT", str(base))
    return base


@pytest.fixture(autouse=True)
def _restore_float_state():
    """Training flushes denormals for speed (torch.set_flush_denormal), a process-wide CPU flag that breaks
    Hypothesis' float generation in later tests of the same run: put it back after every test."""
    yield
    torch = sys.modules.get("torch")
    if torch is not None:
        torch.set_flush_denormal(False)
