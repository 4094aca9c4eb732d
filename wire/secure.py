"""``--secure``: the embedded network with Zenoh's own authentication and access control, on loopback.

The default embedded mesh trusts every process on the machine: anything that opens a loopback socket joins
it and may publish anything (``cmd_vel``, goals, resets, forged poses and scans). With ``--secure`` there is
no mesh: one local router (``arena router --secure``, started first by ``arena demo --secure``) listens on
``tcp/127.0.0.1:ARENA_ZENOH_PORT`` with user-password authentication and :data:`ACCESS_CONTROL`, and every
part joins it as a client with its role's password. The passwords are random, made once, in
``DIR/credentials.txt`` (mode 0600, its folder 0700): a process that cannot read that file cannot join.

:data:`ACCESS_CONTROL` is the ``access_control`` block of ``deploy/zenoh/router-acl.json5`` (the multi-host
router); ``tests/test_wire_secure.py`` keeps the two equal.
"""

from __future__ import annotations

import os
import secrets
from pathlib import Path

# The role of each ``arena`` command that joins the network; any other command (health, ...) only reads.
# ``arena stop`` stands in for the service when it is unreachable (zero Twists, the agent's stop).
COMMAND_ROLES = {"sim": "robot", "agent": "agent", "tracker": "tracker", "serve": "evaluation", "stop": "evaluation"}
ROLES = ("agent", "tracker", "robot", "evaluation", "viewer")
CREDENTIALS = "credentials.txt"


def _publish(rule_id: str, key_exprs: list[str], messages: tuple[str, ...] = ()) -> dict:
    return {"id": rule_id, "permission": "allow", "flows": ["ingress"], "messages": ["put", "liveliness_token", *messages],
            "key_exprs": key_exprs}


# Deny unless allowed. Everyone may subscribe, watch liveliness and get what the router forwards; what a
# client may *send* (samples, liveliness tokens, queryables, queries) is limited to the keys its role owns.
ACCESS_CONTROL = {
    "enabled": True,
    "default_permission": "deny",
    "rules": [
        {"id": "read-anything", "permission": "allow", "flows": ["ingress", "egress"],
         "messages": ["declare_subscriber", "reply", "declare_liveliness_subscriber", "liveliness_query"],
         "key_exprs": ["**"]},
        {"id": "deliver", "permission": "allow", "flows": ["egress"],
         "messages": ["put", "delete", "query", "liveliness_token"], "key_exprs": ["**"]},
        _publish("command-robots", ["**/cmd_vel", "arena/*/agent/status", "arena/*/agent/decision", "arena/*/agent/alive"]),
        {"id": "answer-selection", "permission": "allow", "flows": ["ingress"], "messages": ["declare_queryable"],
         "key_exprs": ["arena/*/agent/select"]},
        _publish("publish-poses", ["**/tracked_pose", "arena/*/tracker/**"]),
        _publish("publish-sensors", ["**/scan", "**/odom", "**/camera/**", "arena/*/robot/**", "arena/*/sim/**"],
                 ("declare_queryable",)),
        _publish("run-trials", ["**/goal_pose", "arena/eval/**", "arena/*/agent/control", "arena/*/agent/select",
                                "arena/*/sim/reset"], ("query",)),
        # The emergency stop's zero Twists (evaluation.estop): Zenoh cannot check a payload, so the service is
        # trusted to send only zeros, as it is trusted with the goals.
        _publish("stop-robots", ["**/cmd_vel"]),
    ],
    "subjects": [
        {"id": "agents", "usernames": ["agent"]},
        {"id": "trackers", "usernames": ["tracker"]},
        {"id": "robots", "usernames": ["robot"]},
        {"id": "evaluation", "usernames": ["evaluation"]},
        {"id": "viewers", "usernames": ["viewer"]},
    ],
    "policies": [
        {"rules": ["read-anything", "deliver"], "subjects": ["agents", "trackers", "robots", "evaluation", "viewers"]},
        {"rules": ["command-robots", "answer-selection"], "subjects": ["agents"]},
        {"rules": ["publish-poses"], "subjects": ["trackers"]},
        {"rules": ["publish-sensors"], "subjects": ["robots"]},
        {"rules": ["run-trials", "stop-robots"], "subjects": ["evaluation"]},
    ],
}


def default_dir() -> Path:
    """Where ``--secure`` keeps its credentials unless ``--secure-dir`` says: ``$ARENA_DATA_DIR/zenoh-secure``
    (``./data/zenoh-secure``), beside the service's token."""
    return Path(os.environ.get("ARENA_DATA_DIR", "data")) / "zenoh-secure"


def credentials(directory: Path) -> dict[str, str]:
    """Every role's password, made on first use. Whichever process comes first writes the file (complete,
    0600, linked into place so a concurrent reader never sees half of it); the others read it."""
    directory = Path(directory)
    path = directory / CREDENTIALS
    if not path.exists():
        directory.mkdir(mode=0o700, parents=True, exist_ok=True)
        tmp = directory / f".{CREDENTIALS}.{os.getpid()}"
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
        with os.fdopen(fd, "w") as f:
            f.writelines(f"{role}:{secrets.token_urlsafe(24)}\n" for role in ROLES)
        try:
            os.link(tmp, path)
        except FileExistsError:
            pass
        finally:
            tmp.unlink()
    if path.stat().st_mode & 0o077:
        raise ValueError(f"{path} is readable by other users: chmod 600 it (it holds the network's passwords)")
    users = dict(line.split(":", 1) for line in path.read_text().split() if ":" in line)
    missing = [r for r in ROLES if r not in users]
    if missing:
        raise ValueError(f"{path}: no password for {', '.join(missing)}; delete the file to make new ones")
    return users


def router_settings(directory: Path, endpoint: str) -> dict[str, object]:
    """Config entries of the loopback router: ``endpoint``, the password file, access control."""
    credentials(directory)
    return {"mode": "router", "listen/endpoints": [endpoint],
            "transport/auth/usrpwd/dictionary_file": str(Path(directory).resolve() / CREDENTIALS),
            "access_control": ACCESS_CONTROL}


def client_settings(directory: Path, role: str, endpoint: str) -> dict[str, object]:
    """Config entries of a part joining the router at ``endpoint`` as ``role``."""
    if role not in ROLES:
        raise ValueError(f"unknown Zenoh role {role!r}: expected one of {', '.join(ROLES)}")
    return {"mode": "client", "connect/endpoints": [endpoint],
            "transport/auth/usrpwd": {"user": role, "password": credentials(directory)[role]}}
