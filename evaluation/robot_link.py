"""The runner's side of the wire: what it hears from every robot and what it sends them.

One set of wildcard subscribers covers every robot namespace on the network (``**/tracked_pose``,
``**/odom``, ``**/scan``, ``**/cmd_vel``, ``**/battery_state``, ``arena/**/agent/status``, ``arena/**/tracker/status``,
``arena/**/sim/event`` and the agents' liveliness tokens), so a robot needs no configuration
here beyond its namespace: a session's or ``arena serve --robot``'s (``admits``, from
:class:`evaluation.namespaces.TrackedNamespaces`); messages of any other namespace are dropped here.
The bus starts in two steps: building it declares nothing, :meth:`RobotBus.start` declares the subscribers,
so the listener is complete (its ``bus`` attribute included) before the first callback, which for the
agents' liveliness history comes at once.
With ``camera`` (a key), the overhead camera's frames go to ``on_camera`` raw, with their capture stamp read
from the header alone (:func:`wire.codecs.header_stamp`): decoding 30 frames a second is left to the few
that are recorded or viewed (:mod:`evaluation.camera`).
Decoded messages, with their raw CDR bytes for the trial's message log, go to a :class:`BusListener`.
The runner sends goals (``goal_pose``), ``{"command": "stop"}`` and ``{"command": "return", ...}`` to the
agent, picks the agent's model through its ``agent/select`` queryable, and resets virtual robots through
their ``sim/reset`` queryable; it publishes ``cmd_vel`` only in an emergency stop, and then only zero Twists
(:mod:`evaluation.estop`).
"""

from __future__ import annotations

import json
import logging
from collections.abc import Callable
from typing import Any, Protocol

import zenoh

from wire import codecs, keys
from wire.codecs import DecodeError
from wire.keys import own_namespace, ros_namespace
from wire.subscriber import decode_json, subscribe, subscribe_namespaced

log = logging.getLogger(__name__)

ANY = "**"


class BusListener(Protocol):
    def on_pose(self, ns: str, source: str, x: float, y: float, yaw: float, t: float) -> None: ...
    def on_scan(self, ns: str, scan: codecs.Scan, raw: bytes) -> None: ...
    def on_command(self, ns: str, twist: tuple[float, float], raw: bytes) -> None: ...  # (linear.x, angular.z)
    def on_agent_status(self, ns: str, status: dict[str, Any]) -> None: ...
    def on_tracker_status(self, ns: str, status: dict[str, Any]) -> None: ...
    def on_agent_alive(self, ns: str, alive: bool, announced: bool = True) -> None: ...
    def on_sim_event(self, ns: str, event: dict[str, Any]) -> None: ...
    def on_battery(self, ns: str, battery: codecs.Battery) -> None: ...

    def on_camera(self, raw: bytes, t: float) -> None: ...  # a CompressedImage as received, its capture time


class ResetError(RuntimeError):
    """The virtual robot could not be reset (none answered, or it refused the pose)."""


class SelectError(RuntimeError):
    """The agent did not confirm the model a trial needs (none answered, it holds no such model, or it
    answered for another)."""


def _json_object(payload: bytes) -> dict[str, Any]:
    value = decode_json(payload)
    if not isinstance(value, dict):
        raise DecodeError(f"expected a JSON object, got {type(value).__name__}")
    return value


def _with_raw(decoder: Callable[[bytes], Any]) -> Callable[[bytes], tuple[bytes, Any]]:
    return lambda payload: (payload, decoder(payload))


def _ros(topic: str) -> Callable[[str], str | None]:
    return lambda key: ros_namespace(key, topic)


def _own(suffix: str) -> Callable[[str], str | None]:
    return lambda key: own_namespace(key, suffix)


class RobotBus:
    def __init__(self, session: zenoh.Session, listener: BusListener,
                 admits: Callable[[str], bool] = lambda ns: True, camera: str | None = None) -> None:
        self.session, self.listener, self.admits, self.camera = session, listener, admits, camera
        self._entities: list = []

    def start(self) -> None:
        """Declare the subscribers: from here on the listener is called, at once for live agents."""
        listener, root = self.listener, keys.ROOT
        self._entities = [
            self._subscribe(f"{ANY}/tracked_pose", _ros("tracked_pose"), codecs.decode_pose_stamped,
                            lambda ns, p: listener.on_pose(ns, "tracker", p.x, p.y, p.yaw, p.t)),
            self._subscribe(f"{ANY}/odom", _ros("odom"), codecs.decode_odom,
                            lambda ns, o: listener.on_pose(ns, "odom", o.x, o.y, o.yaw, o.t)),
            self._subscribe(f"{ANY}/scan", _ros("scan"), _with_raw(codecs.decode_scan),
                            lambda ns, v: listener.on_scan(ns, v[1], v[0])),
            self._subscribe(f"{ANY}/cmd_vel", _ros("cmd_vel"), _with_raw(codecs.decode_twist),
                            lambda ns, v: listener.on_command(ns, v[1], v[0])),
            self._subscribe(f"{ANY}/battery_state", _ros("battery_state"), codecs.decode_battery, listener.on_battery),
            self._subscribe(f"{root}/{ANY}/agent/status", _own("agent/status"), _json_object, listener.on_agent_status),
            self._subscribe(f"{root}/{ANY}/tracker/status", _own("tracker/status"), _json_object,
                            listener.on_tracker_status),
            self._subscribe(f"{root}/{ANY}/sim/event", _own("sim/event"), _json_object, listener.on_sim_event),
            self.session.liveliness().declare_subscriber(f"{root}/{ANY}/agent/alive", self._agent_alive,
                                                         history=True),
        ]
        if self.camera is not None:
            self._entities.append(subscribe(self.session, self.camera, _with_raw(codecs.header_stamp),
                                            lambda _key, v: listener.on_camera(*v)))

    # --- incoming -------------------------------------------------------------------------------------

    def _subscribe(self, key: str, namespace: Callable[[str], str | None], decoder: Callable[[bytes], Any],
                   deliver: Callable[[str, Any], None]) -> zenoh.Subscriber:
        return subscribe_namespaced(self.session, key, namespace, self.admits, decoder, deliver)

    def _agent_alive(self, sample: zenoh.Sample, announced: bool = True) -> None:
        key = str(sample.key_expr)
        ns = own_namespace(key, "agent/alive")
        if ns is None or not self.admits(ns):
            return
        try:
            self.listener.on_agent_alive(ns, sample.kind == zenoh.SampleKind.PUT, announced)
        except Exception:  # never into Zenoh's thread
            log.exception("liveliness callback for %s failed", key)

    def query_alive(self, ns: str, timeout: float | None = None) -> None:
        """Ask for the agent's liveliness token of ``ns``, which is followed only now (its announcement, if
        any, was dropped or forgotten); a live one is reported as ``on_agent_alive(ns, True, announced=False)``
        (it did not just join: it was there all along). With ``timeout``, return once the answers are in (at
        most that many seconds)."""
        if timeout is None:
            self.session.liveliness().get(keys.agent_alive(ns), handler=self._alive_reply)
            return
        for reply in self.session.liveliness().get(keys.agent_alive(ns), timeout=timeout):
            self._alive_reply(reply)

    def _alive_reply(self, reply: zenoh.Reply) -> None:
        if reply.ok is not None:
            self._agent_alive(reply.ok, announced=False)

    # --- outgoing -------------------------------------------------------------------------------------

    def publish_goal(self, ns: str, x: float, y: float, t: float) -> bytes:
        """Send the goal (frame ``map``, stamped ``t`` on the robot's clock); returns the CDR payload."""
        payload = codecs.encode_pose_stamped(x, y, 0.0, t, "map")
        self.session.put(keys.goal_pose(ns), payload)
        return payload

    def send_stop(self, ns: str) -> None:
        self.session.put(keys.agent_control(ns), json.dumps({"command": "stop"}))

    def send_return(self, ns: str, request: dict[str, Any]) -> None:
        """Ask the agent to drive back to the start (:mod:`evaluation.return_drive`)."""
        self.session.put(keys.agent_control(ns), json.dumps(request))

    def publish_trial_event(self, event: dict[str, Any]) -> None:
        self.session.put(keys.trial_events(), json.dumps(event))

    def _ask(self, key: str, request: dict, timeout: float, error: type[Exception], what: str) -> dict[str, Any] | None:
        """The JSON object of the first reply of queryable ``key`` (None: no reply in time); ``error`` when the
        reply is an error or unreadable, or does not say ``"ok": true``."""
        for reply in self.session.get(key, payload=json.dumps(request), timeout=timeout):
            if reply.ok is None:
                raise error(f"{what} failed: {reply.err.payload.to_string()}")
            try:
                return _json_object(reply.ok.payload.to_bytes())
            except DecodeError as exc:
                raise error(f"{what}: unreadable reply: {exc}") from None
        return None

    def reset(self, ns: str, pose: tuple[float, float, float], timeout: float) -> tuple[float, float, float]:
        """Move the virtual robot to ``pose`` through its reset queryable; returns the pose it reports."""
        answer = self._ask(keys.sim_reset(ns), {"x": pose[0], "y": pose[1], "yaw": pose[2]}, timeout, ResetError,
                           f"reset of '{ns or '/'}'")
        if answer is None:
            raise ResetError(f"no virtual robot answered on {keys.sim_reset(ns)} within {timeout} s "
                             "(is `arena sim robot` running with this namespace?)")
        if answer.get("ok") is not True:
            raise ResetError(f"the virtual robot '{ns or '/'}' refused the reset: {answer.get('error')}")
        x, y, yaw = (float(v) for v in answer.get("pose", pose))
        return x, y, yaw

    def select_model(self, ns: str, model_id: str, timeout: float) -> dict[str, Any]:
        """Tell the agent of ``ns`` to drive with ``model_id`` from now on; returns its confirmation
        (``model``, ``hash``, ``algorithm``, ``source``)."""
        where = f"'{ns or '/'}'"
        answer = self._ask(keys.agent_select(ns), {"model": model_id}, timeout, SelectError,
                           f"model selection on {where}")
        if answer is None:
            raise SelectError(f"no agent answered on {keys.agent_select(ns)} within {timeout} s (start it with "
                              f"`arena agent run --model {model_id} ...`, one --model per model of the session)")
        if answer.get("ok") is not True:
            held = answer.get("models")
            holds = f" (it holds {', '.join(map(str, held))})" if isinstance(held, list) else ""
            raise SelectError(f"the agent of {where} refused model {model_id!r}: {answer.get('error')}{holds}")
        if answer.get("model") != model_id:
            raise SelectError(f"the agent of {where} was asked for model {model_id!r} and confirmed "
                              f"{answer.get('model')!r}")
        return answer

    def close(self) -> None:
        for entity in self._entities:
            entity.undeclare()
