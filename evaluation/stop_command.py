"""``arena stop``: the emergency stop from a terminal.

It asks the evaluation service (``POST /api/stop`` with the API token): the service zeroes the robot's
velocity itself for its hold time, tells the agent to stop, aborts the running trial (``emergency_stop``) and
pauses the robot's sessions, so the stop is on record and nothing starts again until an operator resumes.

When the service cannot be reached (not running, hung, another host down), a stop must still stop: unless
``--no-direct``, ``arena stop`` then publishes the zero Twists itself over Zenoh, on the robot's ``cmd_vel``
(``--namespace``, or every robot whose agent or virtual robot holds a liveliness token) for ``--hold``
seconds, and the stop command to its agent. On the ``--secure`` network it joins as the evaluation role,
the one role besides the agent that may publish ``cmd_vel`` (``deploy/zenoh/router-acl.json5``). Nothing is
recorded then: it says so, and exits 1 (0: the service stopped it; 2: neither worked).
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import httpx

from evaluation.client import ApiError, EvaluationClient
from evaluation.estop import RATE, ZERO
from evaluation.schemas import StopRequest
from wire import keys

DIRECT_HOLD = 2.0  # s of zero Twists when the service is unreachable
DISCOVER_FOR = 1.0  # s to wait for the robots' liveliness tokens


def _token(args: argparse.Namespace) -> str:
    """The API token, or "" (said on stderr) when it cannot be read: the stop still goes out, and a service that
    refuses it answers 401, while an unreachable one is bypassed."""
    from evaluation.auth import TokenFileError, read_token
    from evaluation.settings import Settings

    path = args.token_file or Settings(**({"data_dir": args.data_dir} if args.data_dir else {})).token_path
    try:
        return read_token(path)
    except TokenFileError as exc:
        print(f"arena stop: {exc} (give --token-file, or --data-dir of the service)", file=sys.stderr)
        return ""


def robots_alive(session, timeout: float = DISCOVER_FOR) -> list[str]:
    """The namespaces whose agent or virtual robot holds a liveliness token now."""
    found = set()
    for suffix in ("agent/alive", "robot/alive"):
        for reply in session.liveliness().get(f"{keys.ROOT}/**/{suffix}", timeout=timeout):
            if reply.ok is not None:
                ns = str(reply.ok.key_expr)[len(keys.ROOT) + 1: -len(suffix) - 1]
                found.add("" if ns == "_" else ns)
    return sorted(found)


def stop_directly(args: argparse.Namespace, hold: float = DIRECT_HOLD) -> list[str]:
    """Zero Twists on the robots' ``cmd_vel`` and a stop to their agents, over Zenoh; returns the namespaces."""
    from wire.options import zenoh_options
    from wire.session import open_session

    session = open_session(zenoh_options(args))
    try:
        targets = [keys.check_namespace(args.namespace)] if args.namespace is not None else robots_alive(session)
        publishers = [session.declare_publisher(keys.cmd_vel(ns)) for ns in targets]
        stop = json.dumps({"command": "stop"})
        for ns in targets:
            session.put(keys.agent_control(ns), stop)
        until = time.monotonic() + hold
        while time.monotonic() < until:
            for pub in publishers:
                pub.put(ZERO)
            time.sleep(1.0 / RATE)
        return targets
    finally:
        session.close()


def run_stop(args: argparse.Namespace) -> int:
    token = _token(args)
    request = StopRequest(namespace=args.namespace, operator=args.operator, reason=args.reason)
    with EvaluationClient(args.url, token, timeout=args.timeout, retries=0) as api:
        try:
            out = api.emergency_stop(request)
        except ApiError as exc:
            print(f"arena stop: the service refused: {exc}", file=sys.stderr)
            return 2
        except httpx.TransportError as exc:
            print(f"arena stop: the evaluation service at {args.url} is unreachable ({type(exc).__name__}: "
                  f"{exc})", file=sys.stderr)
            if args.no_direct:
                return 2
        else:
            robots = ", ".join(ns or "/" for ns in out.namespaces) or "none known"
            print(f"stopped: {robots} (zero velocity for {out.hold_s:g} s); trials aborted: "
                  f"{out.trials_aborted or 'none'}; sessions paused: {out.sessions_paused or 'none'} "
                  "(resume them on the dashboard or POST /api/sessions/ID/resume)", flush=True)
            return 0
    targets = stop_directly(args)
    if not targets:
        print("arena stop: no robot found on the Zenoh network (no agent or robot liveliness token); give "
              "--namespace", file=sys.stderr)
        return 2
    print(f"published zero velocity directly on {', '.join(keys.cmd_vel(ns) for ns in targets)} for "
          f"{DIRECT_HOLD:g} s and told the agents to stop; NOT recorded: the running trial is not aborted and no "
          "session is paused until the service is back (then run arena stop again)", flush=True)
    return 1
