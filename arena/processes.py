"""Start and stop a group of ``arena`` child processes (the demo, the reproduction, the multi-process tests).

Each child is a real process of its own, exactly as a user would start it by hand; the group forwards their
output with a name prefix, and on exit stops them in reverse order: SIGTERM, then SIGKILL after a grace
period, so nothing is left running after Ctrl-C.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from typing import IO


@dataclass
class Child:
    name: str
    argv: list[str]
    proc: subprocess.Popen
    lines: list[str] = field(default_factory=list)

    @property
    def alive(self) -> bool:
        return self.proc.poll() is None


def terminate(proc: subprocess.Popen, grace: float = 5.0) -> int | None:
    """SIGTERM, then SIGKILL if ``proc`` is still there after ``grace`` seconds; returns its exit code."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(grace)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(5)
    return proc.returncode


def arena_argv(*args: str) -> list[str]:
    """Command line running ``arena ARGS`` with this interpreter (works without the console script on PATH)."""
    return [sys.executable, "-m", "arena.cli", *args]


class ProcessGroup:
    """Context manager owning child processes; ``echo`` prints their output prefixed with their names."""

    def __init__(self, echo: IO[str] | None = None, env: dict[str, str] | None = None) -> None:
        self.children: list[Child] = []
        self.echo = echo
        self.env = {**os.environ, "PYTHONUNBUFFERED": "1", **(env or {})}

    def start(self, name: str, argv: list[str]) -> Child:
        proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=self.env,
                                start_new_session=True)  # Ctrl-C reaches the group leader only; we stop children
        child = Child(name, argv, proc)
        threading.Thread(target=self._pump, args=(child,), daemon=True).start()
        self.children.append(child)
        return child

    def _pump(self, child: Child) -> None:
        for line in child.proc.stdout:
            child.lines.append(line.rstrip("\n"))
            if self.echo:
                print(f"[{child.name}] {line}", end="", file=self.echo, flush=True)

    def wait_for_line(self, child: Child, text: str, timeout: float) -> str:
        """Block until ``child`` prints a line containing ``text``; raise with its output if it dies first."""
        deadline = time.monotonic() + timeout
        seen = 0
        while time.monotonic() < deadline:
            for line in child.lines[seen:]:
                if text in line:
                    return line
            seen = len(child.lines)
            if not child.alive:
                raise RuntimeError(f"{child.name} exited with {child.proc.returncode}:\n" + "\n".join(child.lines[-20:]))
            time.sleep(0.05)
        raise TimeoutError(f"{child.name} did not print {text!r} within {timeout:.0f} s:\n" + "\n".join(child.lines[-20:]))

    def stop(self, child: Child, grace: float = 5.0) -> int | None:
        return terminate(child.proc, grace)

    def kill(self, child: Child) -> None:
        """SIGKILL: for the fault tests, which must see what an abrupt death leaves behind."""
        if child.alive:
            child.proc.kill()
            child.proc.wait(5)

    def stop_all(self, grace: float = 5.0) -> None:
        for child in reversed(self.children):
            self.stop(child, grace)

    def __enter__(self) -> ProcessGroup:
        return self

    def __exit__(self, *exc) -> None:
        self.stop_all()
