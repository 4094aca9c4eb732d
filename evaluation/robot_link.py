"""The runner's side of the wire: what it hears from every robot and what it sends them.

One set of wildcard subscribers covers every robot namespace on the network (``**/tracked_pose``,
``**/odom``, ``**/scan``, ``**/cmd_vel``, ``arena/**/agent/status``, ``arena/**/tracker/status``,
``arena/**/sim/event`` and the agents' liveliness tokens), so a robot needs no configuration
here beyond its namespace: a session's or ``arena serve --robot``'s (``admits``, from
:class:`evaluation.namespaces.TrackedNamespaces`); messages of any other namespace are dropped here.
The bus starts in two steps: building it declares nothing, :meth:`RobotBus.start` declares the subscribers,
so the listener is complete (its ``bus`` attribute included) before the first callback, which for the
agents' liveliness history comes at once.
Decoded messages, with their raw CDR bytes for the trial's message log, go to a :class:`BusListener`.
The runner never publishes ``cmd_vel``: it sends goals (``goal_pose``) and ``{"command": "stop"}`` to the
agent, and resets virtual robots through their ``sim/reset`` queryable.
"""

from __future__ import annotations

import json
import logging
from collections.abc import Callable
from typing import Any, Protocol

import zenoh

from wire import codecs, keys
from wire.codecs import DecodeError
from wire.subscriber import decode_json, subscribe

log = logging.getLogger(__name__)

ANY = "**"


class BusListener(Protocol):
    def on_pose(self, ns: str, source: str, x: float, y: float, yaw: float, t: float) -> None: ...
    def on_scan(self, ns: str, scan: codecs.Scan, raw: bytes) -> None: ...
    def on_command(self, ns: str, twist: tuple[float, float], raw: bytes) -> None: ...  # (linear.x, angular.z)
    def on_agent_status(self, ns: str, status: dict[str, Any]) -> None: ...
    def on_tracker_status(self, ns: str, status: dict[str, Any]) -> None: ...
    def on_agent_alive(self, ns: str, alive: bool) -> None: ...
    def on_sim_event(self, ns: str, event: dict[str, Any]) -> None: ...


class ResetError(RuntimeError):
    """The virtual robot could not be reset (none answered, or it refused the pose)."""


def _json_object(payload: bytes) -> dict[str, Any]:
    value = decode_json(payload)
    if not isinstance(value, dict):
        raise DecodeError(f"expected a JSON object, got {type(value).__name__}")
    return value


def _with_raw(decoder: Callable[[bytes], Any]) -> Callable[[bytes], tuple[bytes, Any]]:
    return lambda payload: (payload, decoder(payload))


def _valid(ns: str) -> str | None:
    try:
        return keys.check_namespace(ns)
    except ValueError:
        return None


def ros_namespace(key: str, topic: str) -> str | None:
    """The robot namespace of a ROS topic key; None for a key of this project's own ``arena/`` root or one
    whose prefix is no valid namespace."""
    ns = keys.namespace_of(key, topic)
    return None if ns == keys.ROOT or ns.startswith(keys.ROOT + "/") else _valid(ns)


def own_namespace(key: str, suffix: str) -> str | None:
    """The namespace in ``arena/NS/<suffix>`` ('_' stands for none); None if it is no valid namespace."""
    ns = key[len(keys.ROOT) + 1: -len(suffix) - 1]
    return "" if ns == "_" else _valid(ns)


class RobotBus:
    def __init__(self, session: zenoh.Session, listener: BusListener,
                 admits: Callable[[str], bool] = lambda ns: True) -> None:
        self.session, self.listener, self.admits = session, listener, admits
        self._entities: list = []

    def start(self) -> None:
        """Declare the subscribers: from here on the listener is called, at once for live agents."""
        session = self.session
        self._entities = [
            subscribe(session, f"{ANY}/tracked_pose", codecs.decode_pose_stamped, self._tracked_pose),
            subscribe(session, f"{ANY}/odom", codecs.decode_odom, self._odom),
            subscribe(session, f"{ANY}/scan", _with_raw(codecs.decode_scan), self._scan),
            subscribe(session, f"{ANY}/cmd_vel", _with_raw(codecs.decode_twist), self._cmd_vel),
            subscribe(session, f"{keys.ROOT}/{ANY}/agent/status", _json_object, self._agent_status),
            subscribe(session, f"{keys.ROOT}/{ANY}/tracker/status", _json_object, self._tracker_status),
            subscribe(session, f"{keys.ROOT}/{ANY}/sim/event", _json_object, self._sim_event),
            session.liveliness().declare_subscriber(f"{keys.ROOT}/{ANY}/agent/alive", self._agent_alive, history=True),
        ]

    # --- incoming -------------------------------------------------------------------------------------

    def _tracked_pose(self, key: str, pose: codecs.Pose2DStamped) -> None:
        ns = ros_namespace(key, "tracked_pose")
        if ns is not None and self.admits(ns):
            self.listener.on_pose(ns, "tracker", pose.x, pose.y, pose.yaw, pose.t)

    def _odom(self, key: str, odom: codecs.Odom2D) -> None:
        ns = ros_namespace(key, "odom")
        if ns is not None and self.admits(ns):
            self.listener.on_pose(ns, "odom", odom.x, odom.y, odom.yaw, odom.t)

    def _scan(self, key: str, value: tuple[bytes, codecs.Scan]) -> None:
        ns = ros_namespace(key, "scan")
        if ns is not None and self.admits(ns):
            self.listener.on_scan(ns, value[1], value[0])

    def _cmd_vel(self, key: str, value: tuple[bytes, tuple[float, float]]) -> None:
        ns = ros_namespace(key, "cmd_vel")
        if ns is not None and self.admits(ns):
            self.listener.on_command(ns, value[1], value[0])

    def _agent_status(self, key: str, status: dict[str, Any]) -> None:
        ns = own_namespace(key, "agent/status")
        if ns is not None and self.admits(ns):
            self.listener.on_agent_status(ns, status)

    def _tracker_status(self, key: str, status: dict[str, Any]) -> None:
        ns = own_namespace(key, "tracker/status")
        if ns is not None and self.admits(ns):
            self.listener.on_tracker_status(ns, status)

    def _sim_event(self, key: str, event: dict[str, Any]) -> None:
        ns = own_namespace(key, "sim/event")
        if ns is not None and self.admits(ns):
            self.listener.on_sim_event(ns, event)

    def _agent_alive(self, sample: zenoh.Sample) -> None:
        key = str(sample.key_expr)
        ns = own_namespace(key, "agent/alive")
        if ns is None or not self.admits(ns):
            return
        try:
            self.listener.on_agent_alive(ns, sample.kind == zenoh.SampleKind.PUT)
        except Exception:  # never into Zenoh's thread
            log.exception("liveliness callback for %s failed", key)

    def query_alive(self, ns: str) -> None:
        """Ask for the agent's liveliness token of ``ns``, which is followed only now (its announcement, if
        any, was dropped or forgotten); a live one is reported as ``on_agent_alive(ns, True)``."""
        self.session.liveliness().get(keys.agent_alive(ns), handler=self._alive_reply)

    def _alive_reply(self, reply: zenoh.Reply) -> None:
        if reply.ok is not None:
            self._agent_alive(reply.ok)

    # --- outgoing -------------------------------------------------------------------------------------

    def publish_goal(self, ns: str, x: float, y: float, t: float) -> bytes:
        """Send the goal (frame ``map``, stamped ``t`` on the robot's clock); returns the CDR payload."""
        payload = codecs.encode_pose_stamped(x, y, 0.0, t, "map")
        self.session.put(keys.goal_pose(ns), payload)
        return payload

    def send_stop(self, ns: str) -> None:
        self.session.put(keys.agent_control(ns), json.dumps({"command": "stop"}))

    def publish_trial_event(self, event: dict[str, Any]) -> None:
        self.session.put(keys.trial_events(), json.dumps(event))

    def reset(self, ns: str, pose: tuple[float, float, float], timeout: float) -> tuple[float, float, float]:
        """Move the virtual robot to ``pose`` through its reset queryable; returns the pose it reports."""
        request = json.dumps({"x": pose[0], "y": pose[1], "yaw": pose[2]})
        for reply in self.session.get(keys.sim_reset(ns), payload=request, timeout=timeout):
            if reply.ok is None:
                raise ResetError(f"reset of '{ns or '/'}' failed: {reply.err.payload.to_string()}")
            try:
                answer = _json_object(reply.ok.payload.to_bytes())
            except DecodeError as exc:
                raise ResetError(f"reset of '{ns or '/'}': unreadable reply: {exc}") from None
            if answer.get("ok") is not True:
                raise ResetError(f"the virtual robot '{ns or '/'}' refused the reset: {answer.get('error')}")
            x, y, yaw = (float(v) for v in answer.get("pose", pose))
            return x, y, yaw
        raise ResetError(f"no virtual robot answered on {keys.sim_reset(ns)} within {timeout} s "
                         "(is `arena sim robot` running with this namespace?)")

    def close(self) -> None:
        for entity in self._entities:
            entity.undeclare()
