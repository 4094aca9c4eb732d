"""The one place a Zenoh session is built.

Embedded default (no router, no network): every process is a Zenoh *peer* on 127.0.0.1 with multicast
scouting off. Each listens on the first free port of a small loopback range and connects to every other
port of the range; gossip then meshes late joiners. So `arena sim robot`, `arena agent run` and
`arena serve` started in any order on one machine find each other with no configuration.

Secure embedded (``--secure``, ``wire.secure``): one local router with passwords and access control by role,
every part its client, so only the parts may join and each publishes only what its role owns.

Across machines: ``--connect tcp/HOST:7447`` makes the process a *client* of a Zenoh router (or pass a
full Zenoh config file with ``--zenoh-config``).
"""

from __future__ import annotations

import json
import logging
import os
import socket
from dataclasses import dataclass, field

import zenoh

from wire import secure

log = logging.getLogger(__name__)

DEFAULT_PORT_BASE = 7450
PORT_SPAN = 20
ROUTER_PORT = 7447


def client_connect_timeout_ms() -> int:
    """How long a client waits for its router at start (``ARENA_ZENOH_CONNECT_TIMEOUT`` seconds, default 15)."""
    return int(float(os.environ.get("ARENA_ZENOH_CONNECT_TIMEOUT", "15")) * 1000)


def port_base() -> int:
    """First port of the embedded loopback range (``ARENA_ZENOH_PORT`` moves it, e.g. to isolate tests)."""
    return int(os.environ.get("ARENA_ZENOH_PORT", DEFAULT_PORT_BASE))


@dataclass
class ZenohOptions:
    """How to join the Zenoh network; built from the CLI by ``wire.options.zenoh_options``."""

    mode: str | None = None  # peer | client | router; None: peer, or client when connect is given
    connect: list[str] = field(default_factory=list)
    listen: list[str] = field(default_factory=list)
    config_file: str | None = None
    secure: str | None = None  # the credentials folder of the secure embedded network; None: not secure
    role: str = "viewer"  # who this process is on the secure network (``wire.secure.ROLES``)

    def __post_init__(self) -> None:
        if self.secure and (self.connect or self.listen or self.config_file or self.mode not in (None, "router")):
            raise ValueError("--secure is the embedded network on this machine: it takes no --connect, --listen, "
                             "--mode or --zenoh-config (for several hosts see deploy/zenoh/)")

    @property
    def embedded(self) -> bool:
        """The default loopback peer mesh."""
        return not (self.secure or self.connect or self.listen or self.config_file or self.mode in ("client", "router"))


def secure_endpoint() -> str:
    """Where the secure embedded network's router listens: the first port of the embedded range."""
    return f"tcp/127.0.0.1:{port_base()}"


def _free_port(ports: range) -> int | None:
    for port in ports:
        with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
            try:
                s.bind(("127.0.0.1", port))
            except OSError:
                continue
            return port
    return None


def _set(conf: zenoh.Config, key: str, value: object) -> None:
    conf.insert_json5(key, json.dumps(value))


def build_config(opts: ZenohOptions | None = None, skip: int = 0) -> zenoh.Config:
    """A Zenoh config for ``opts`` (embedded loopback mesh by default; ``skip`` ports already lost to a race)."""
    opts = opts or ZenohOptions()
    conf = zenoh.Config.from_file(opts.config_file) if opts.config_file else zenoh.Config()
    if opts.config_file and not (opts.mode or opts.connect or opts.listen):
        return conf
    _set(conf, "scouting/multicast/enabled", False)
    # Fail fast on startup would turn "router not up yet" into a crash; keep retrying in the background.
    _set(conf, "connect/timeout_ms", 0)
    _set(conf, "connect/exit_on_failure", False)
    _set(conf, "connect/retry", {"period_init_ms": 250, "period_max_ms": 1000, "period_increase_factor": 2})
    if opts.secure:
        if opts.mode == "router":
            entries = secure.router_settings(opts.secure, secure_endpoint())
        else:
            entries = {**secure.client_settings(opts.secure, opts.role, secure_endpoint()),
                       "connect/timeout_ms": client_connect_timeout_ms()}
        for key, value in entries.items():
            _set(conf, key, value)
        return conf
    if opts.embedded:
        base = port_base()
        ports = range(base, base + PORT_SPAN)
        own = _free_port(ports[skip:])
        _set(conf, "mode", "peer")
        _set(conf, "listen/endpoints", [f"tcp/127.0.0.1:{own}"] if own else ["tcp/127.0.0.1:0"])
        _set(conf, "connect/endpoints", [f"tcp/127.0.0.1:{p}" for p in ports if p != own])
        return conf
    mode = opts.mode or ("client" if opts.connect else "peer")
    _set(conf, "mode", mode)
    if mode == "client":  # a client needs its router: wait for it a while, then fail with a clear error
        _set(conf, "connect/timeout_ms", client_connect_timeout_ms())
    if opts.connect:
        _set(conf, "connect/endpoints", opts.connect)
    if opts.listen:
        _set(conf, "listen/endpoints", opts.listen)
    elif mode == "router":
        _set(conf, "listen/endpoints", [f"tcp/127.0.0.1:{ROUTER_PORT}"])
    elif mode == "peer":
        _set(conf, "listen/endpoints", ["tcp/127.0.0.1:0"])
    return conf


def open_session(opts: ZenohOptions | None = None) -> zenoh.Session:
    """Open a Zenoh session; close it with ``session.close()`` (``wire.lifecycle`` does it on signals)."""
    opts = opts or ZenohOptions()
    for attempt in range(PORT_SPAN):
        try:
            session = zenoh.open(build_config(opts, skip=attempt))
            break
        except zenoh.ZError as exc:
            # Two processes starting together can both see the same port free; the loser moves on.
            if opts.embedded and "Address already in use" in str(exc):
                continue
            if "Unable to connect" in str(exc) and opts.secure:
                raise ConnectionError(f"could not join the secure Zenoh router at {secure_endpoint()} as {opts.role} (is "
                                      f"`arena router --secure` running, with the same --secure-dir and ARENA_ZENOH_PORT?)"
                                      f": {exc}") from None
            if "Unable to connect" in str(exc):
                raise ConnectionError(f"could not join Zenoh at {', '.join(opts.connect) or 'the configured endpoints'}"
                                      f" (router down, wrong address, or credentials refused): {exc}") from None
            raise
    else:
        raise RuntimeError(f"no free Zenoh port in 127.0.0.1:{port_base()}-{port_base() + PORT_SPAN - 1}")
    log.debug("zenoh session %s open (%s)", session.zid(), "embedded" if opts.embedded else
              f"secure, {opts.role}" if opts.secure else "configured")
    return session
