"""Layering: the import-linter contracts in pyproject.toml hold (which part of arena may import which), and
the processes that never simulate or train load neither the simulator, gymnasium nor (where they need no
network) torch."""

from __future__ import annotations

import json
import subprocess

import pytest
from helpers import PYTHON, REPO

LINT = ("import sys; from importlinter.cli import lint_imports; "
        "sys.exit(lint_imports(config_filename='pyproject.toml', no_cache=True, no_logo=True))")


def test_import_contracts_hold():
    done = subprocess.run([PYTHON, "-c", LINT], cwd=REPO, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stdout + done.stderr


@pytest.mark.parametrize("module, absent", [
    ("evaluation.app", ["torch", "gymnasium", "sim", "agent.train", "tracker"]),
    ("tracker.node", ["torch", "gymnasium", "sim", "agent"]),
    ("agent.live_node", ["gymnasium", "sim", "agent.train"]),  # the live policy needs torch, not the simulator
    ("viewer.bridge", ["torch", "gymnasium", "sim", "evaluation", "fastapi", "sqlalchemy"]),
])
def test_a_process_loads_only_what_it_needs(module, absent):
    code = (f"import json, sys; import {module}; "
            f"print(json.dumps([m for m in {absent!r} if m in sys.modules]))")
    done = subprocess.run([PYTHON, "-c", code], cwd=REPO, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout) == [], f"importing {module} loaded {done.stdout.strip()}"
