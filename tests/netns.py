"""Test hosts in Linux network namespaces: each namespace is a separate host with its own address, joined
to a hub namespace (the router's host) by a veth pair, so Zenoh traffic really crosses a network link that
a test can cut and restore. Needs root and iproute2; :func:`available` says whether this machine allows it.

Addresses are 10.211.N.0/24 links inside namespaces the test creates itself; nothing leaves the machine.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import uuid
from dataclasses import dataclass, field


def _ip(*args: str) -> None:
    subprocess.run(["ip", *args], check=True, capture_output=True, text=True)


def available() -> str | None:
    """None when namespaces can be made here, else the reason they can't."""
    if os.geteuid() != 0:
        return "network namespaces need root"
    if not shutil.which("ip"):
        return "iproute2 ('ip') is not installed"
    probe = f"arena_probe_{uuid.uuid4().hex[:6]}"
    try:
        _ip("netns", "add", probe)
        _ip("netns", "del", probe)
    except subprocess.CalledProcessError as exc:
        return f"'ip netns add' failed: {exc.stderr.strip()}"
    return None


@dataclass
class Star:
    """A hub namespace with leaf namespaces around it; leaf i has 10.211.i.2, the hub 10.211.i.1 on its side."""

    tag: str = field(default_factory=lambda: uuid.uuid4().hex[:5])
    leaves: dict[str, int] = field(default_factory=dict)

    @property
    def hub(self) -> str:
        return f"ar{self.tag}_hub"

    def ns(self, leaf: str) -> str:
        return f"ar{self.tag}_{leaf}"

    def hub_address(self, leaf: str) -> str:
        return f"10.211.{self.leaves[leaf]}.1"

    def address(self, leaf: str) -> str:
        return f"10.211.{self.leaves[leaf]}.2"

    def _veth(self, leaf: str) -> tuple[str, str]:
        i = self.leaves[leaf]
        return f"ar{self.tag}h{i}", f"ar{self.tag}l{i}"

    def __enter__(self) -> Star:
        _ip("netns", "add", self.hub)
        _ip("-n", self.hub, "link", "set", "lo", "up")
        return self

    def add(self, leaf: str) -> str:
        """Create leaf host ``leaf`` linked to the hub; returns its namespace name."""
        self.leaves[leaf] = len(self.leaves) + 1
        ns, (hub_if, leaf_if) = self.ns(leaf), self._veth(leaf)
        _ip("netns", "add", ns)
        _ip("-n", ns, "link", "set", "lo", "up")
        _ip("link", "add", hub_if, "netns", self.hub, "type", "veth", "peer", "name", leaf_if, "netns", ns)
        _ip("-n", self.hub, "addr", "add", f"{self.hub_address(leaf)}/24", "dev", hub_if)
        _ip("-n", ns, "addr", "add", f"{self.address(leaf)}/24", "dev", leaf_if)
        _ip("-n", self.hub, "link", "set", hub_if, "up")
        _ip("-n", ns, "link", "set", leaf_if, "up")
        return ns

    def cut(self, leaf: str) -> None:
        _ip("-n", self.hub, "link", "set", self._veth(leaf)[0], "down")

    def restore(self, leaf: str) -> None:
        _ip("-n", self.hub, "link", "set", self._veth(leaf)[0], "up")

    def exec_argv(self, namespace: str, argv: list[str]) -> list[str]:
        return ["ip", "netns", "exec", namespace, *argv]

    def __exit__(self, *exc) -> None:
        for leaf in self.leaves:
            subprocess.run(["ip", "netns", "del", self.ns(leaf)], capture_output=True)
        subprocess.run(["ip", "netns", "del", self.hub], capture_output=True)
