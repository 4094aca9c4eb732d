"""``arena agent run``: the live policy on Zenoh.

Subscribes ``scan``, the pose (``tracked_pose`` from the overhead tracker, or ``odom`` in simulation),
``goal_pose`` and, with the tracker, its JSON status; publishes one ``cmd_vel`` per scan, held to the
Burger's limits (:func:`domain.robot.clamp_twist`) whatever the model's actions ask. A watchdog tick
(20 Hz) re-decides when scans stop coming or an input it drives on goes stale, so the robot is told to stop
within about ``--pose-max-age`` (0.3 s) + 0.05 s of its last pose and ``--max-age`` + 0.05 s of its last scan.
A process that did not run for longer than ``max_age`` (SIGSTOP and SIGCONT, swapping: its heartbeat thread,
beating every 0.1 s, finds its last beat that old) drops its goal before it acts on anything that queued up
meanwhile (:meth:`agent.live.LivePolicy.on_stall`), so a woken agent never drives on stale scans or past an
emergency stop still in its queue. Asked to (``{"command": "return"}`` on ``arena/NS/agent/control``) it
drives back to the start instead (:mod:`agent.return_drive`), steering on every pose. It holds a liveliness
token (``arena/NS/agent/alive``) and publishes a JSON status on ``arena/NS/agent/status`` at least twice a
second. After every ``cmd_vel`` it says on ``arena/NS/agent/decision`` what triggered it and the stamps of the
pose and scan it was decided on (:func:`wire.keys.agent_decision`), so the age of what the robot is driven on
can be measured (``bench/pipeline.py``). On SIGINT/SIGTERM it sends a zero Twist and closes.

It may hold several models (``--model A --model B``): the first drives until the evaluation service picks
another through the ``arena/NS/agent/select`` queryable (before each trial of a session of several models);
the status names the one in use (``model_name``, ``model_hash``) and all it holds (``models``).
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import threading
import time

import zenoh

from agent.live import Decision, LivePolicy
from agent.model_file import QModel
from agent.return_drive import GoToPose, ReturnRequest, parse_request
from domain.robot import clamp_twist
from wire import codecs, keys
from wire.codecs import DecodeError
from wire.subscriber import MALFORMED, decode_json, subscribe

log = logging.getLogger(__name__)

WATCHDOG_PERIOD = 0.05  # s
REDECIDE_AFTER = 0.2  # s without a decision (no scans): the watchdog decides
HEARTBEAT_PERIOD = 0.1  # s
STATUS_PERIOD = 0.5    # s


class AgentNode:
    """``models``: every model it holds by name (its ``--model`` argument), the policy's own among them
    (default: that one alone, named by its file)."""

    def __init__(self, session, policy: LivePolicy, namespace: str = "", pose_source: str = "tracker",
                 models: dict[str, QModel] | None = None) -> None:
        if pose_source not in ("tracker", "odom"):
            raise ValueError(f"--pose must be 'tracker' or 'odom', got {pose_source!r}")
        self.models = models or {policy.model.source: policy.model}
        active = [name for name, m in self.models.items() if m is policy.model]
        if not active:
            raise ValueError("the policy's model must be one of the models the agent holds")
        self.active = active[0]
        self.session, self.policy = session, policy
        self.ns, self.pose_source = keys.check_namespace(namespace), pose_source
        self._lock = threading.Lock()
        self.last: Decision = policy.decide()
        self.last_decided = time.monotonic()
        self.last_status = 0.0
        self.latency_ms: float | None = None
        self.commands = 0
        self.stalls = 0
        self._beat = time.monotonic()  # when the heartbeat thread or a command last ran (under _lock)
        self._closing = threading.Event()
        self.returning: _Return | None = None  # a drive back to the start the service asked for
        self._cmd = session.declare_publisher(keys.cmd_vel(self.ns))
        self._status = session.declare_publisher(keys.agent_status(self.ns))
        self._decision = session.declare_publisher(keys.agent_decision(self.ns))
        self._subs = [
            subscribe(session, keys.scan(self.ns), codecs.decode_scan, self._on_scan),
            subscribe(session, keys.goal_pose(self.ns), codecs.decode_pose_stamped, self._on_goal),
            subscribe(session, keys.agent_control(self.ns), decode_json, self._on_control),
        ]
        if pose_source == "tracker":
            self._subs += [
                subscribe(session, keys.tracked_pose(self.ns), codecs.decode_pose_stamped,
                          lambda _k, p: self._on_pose(p.x, p.y, p.yaw, p.t)),
                subscribe(session, keys.tracker_status(self.ns), decode_json, lambda _k, s: policy.on_tracker_status(s)),
                session.liveliness().declare_subscriber(keys.tracker_alive(self.ns), self._on_tracker_liveliness,
                                                        history=True),
            ]
        else:
            self._subs.append(subscribe(session, keys.odom(self.ns), codecs.decode_odom,
                                        lambda _k, o: self._on_pose(o.x, o.y, o.yaw, o.t)))
        self._select = session.declare_queryable(keys.agent_select(self.ns), self._on_select)
        self._alive = session.liveliness().declare_token(keys.agent_alive(self.ns))
        self._heart = threading.Thread(target=self._beating, name="agent-heartbeat", daemon=True)
        self._heart.start()

    def _on_control(self, _key: str, command) -> None:
        if isinstance(command, dict) and command.get("command") == "return":
            self._start_return(command)
        elif self.policy.on_control(command):
            self.returning = None
            self._act(time.monotonic(), trigger="control")  # the zero Twist goes out now, not at the next scan

    def _on_select(self, query) -> None:
        """Switch to the named model (and hold until the next goal); the reply says which model drives now."""
        try:
            request = decode_json(query.payload.to_bytes() if query.payload is not None else b"")
            name = request.get("model") if isinstance(request, dict) else None
            model = self.models.get(name) if isinstance(name, str) else None
            if model is None:
                reply = {"ok": False, "error": f"this agent holds no model {name!r}", "models": list(self.models)}
            else:
                with self._lock:
                    self.policy.use(model)
                    self.active = name
                self._act(time.monotonic(), announce=True, trigger="select")  # hold at once, say which model drives
                reply = {"ok": True, "model": name, "hash": model.hash, "algorithm": model.algorithm,
                         "source": model.source}
        except (DecodeError, ValueError) as exc:  # unreadable request, or a model the task refuses
            reply = {"ok": False, "error": str(exc), "models": list(self.models)}
        if reply["ok"]:
            log.info("model %s selected", reply["model"])
        else:
            log.warning("model selection refused: %s", reply["error"])
        query.reply(keys.agent_select(self.ns), json.dumps(reply))

    def _start_return(self, command: dict) -> None:
        try:
            request = parse_request(command, self.policy.goal_bounds)
        except ValueError as exc:
            self.policy.refuse(f"return refused: {exc}")
            return
        log.info("returning to the start (%.2f, %.2f, %.0f deg) by %s, %d waypoints", request.pose[0],
                 request.pose[1], math.degrees(request.pose[2]), request.controller, len(request.path))
        self.policy.on_control({"command": "stop"})  # the trial's goal is over
        if request.controller == "policy":
            self.policy.on_goal(codecs.Pose2DStamped(request.pose[0], request.pose[1], 0.0, 0.0))
        self.returning = _Return(request)
        self._act(time.monotonic(), trigger="return")

    def _on_goal(self, _key: str, goal: codecs.Pose2DStamped) -> None:
        if self.policy.on_goal(goal):
            self.returning = None  # the next trial begins

    def _on_pose(self, x: float, y: float, yaw: float, stamp: float) -> None:
        received = time.monotonic()
        self.policy.on_pose(x, y, yaw, stamp)
        r = self.returning
        if r is not None and r.steering:
            self._act(received, trigger="pose")  # the go-to-pose controller steers on every pose, not every scan

    def _decide(self) -> Decision:
        r = self.returning
        if r is None:
            return self.policy.decide()
        if not r.steering:
            decision = self.policy.decide()
            if decision.reason != "goal reached":
                return decision
            r.steering = True  # the policy is within its goal radius: the controller does the rest
        pose, why = self.policy.pose_now()
        if pose is None:
            return Decision(0.0, 0.0, "holding", why)
        v, w = r.controller.command(*pose)
        distance = math.hypot(r.request.pose[0] - pose[0], r.request.pose[1] - pose[1])
        if r.controller.phase == "done":
            return Decision(0.0, 0.0, "holding", "at start", distance=distance)
        return Decision(v, w, "driving", "", distance=distance)

    def _on_tracker_liveliness(self, sample) -> None:
        """The tracker's token went away (process died, link lost): hold now, not when the pose is stale."""
        if sample.kind == zenoh.SampleKind.DELETE:
            self.policy.on_tracker_status({"state": "lost"})
            self._act(time.monotonic(), trigger="tracker lost")

    def _on_scan(self, _key: str, scan: codecs.Scan) -> None:
        received = time.monotonic()
        self.policy.on_scan(scan)
        self._act(received, trigger="scan")

    def _heartbeat(self) -> bool:
        """Under ``_lock``: a gap over ``max_age`` since the last beat means the process was stalled (True)."""
        now = time.monotonic()
        stalled = now - self._beat > self.policy.max_age
        if stalled:
            self.stalls += 1
            self.policy.on_stall(now - self._beat)
        self._beat = now
        return stalled

    def _beating(self) -> None:
        while not self._closing.wait(HEARTBEAT_PERIOD):
            with self._lock:
                stalled = self._heartbeat()
            if stalled:
                self._act(time.monotonic(), trigger="stall")  # the zero Twist and the "stalled" status go out now

    def _act(self, since: float, announce: bool = False, *, trigger: str) -> None:
        """Decide and send one command; ``since``: when what triggered it arrived (monotonic)."""
        with self._lock:  # scan callbacks and the watchdog never interleave their commands
            self._heartbeat()
            decision = self._decide()
            linear, angular = clamp_twist(decision.linear, decision.angular)
            self._cmd.put(codecs.encode_twist(linear, angular))
            sent = time.time()
            self.latency_ms = (time.monotonic() - since) * 1e3
            self._say_decided(decision, linear, angular, sent, trigger, self.latency_ms)
            changed = decision.state != self.last.state or decision.reason != self.last.reason
            self.last, self.last_decided = decision, time.monotonic()
            self.commands += 1
            if announce or changed or time.monotonic() - self.last_status >= STATUS_PERIOD:
                self._publish_status()

    def _say_decided(self, decision: Decision, linear: float, angular: float, sent: float, trigger: str,
                     latency_ms: float | None) -> None:
        """The ``arena/NS/agent/decision`` record of the command just sent (under ``_lock``)."""
        self._decision.put(json.dumps({
            "t": sent, "trigger": trigger, "linear": linear, "angular": angular, "state": decision.state,
            "reason": decision.reason, "pose_stamp": decision.pose_stamp, "scan_stamp": decision.scan_stamp,
            "latency_ms": None if latency_ms is None else round(latency_ms, 3)}))

    def tick(self) -> None:
        """Watchdog: without fresh scans nobody calls :meth:`_act`; re-decide (and so stop) from here."""
        now = time.monotonic()
        if now - self.last_decided >= REDECIDE_AFTER or (not self.last.holding and self.policy.stale()):
            self._act(now, trigger="watchdog")
        elif now - self.last_status >= STATUS_PERIOD:
            with self._lock:
                self._publish_status()

    def status(self) -> dict:
        """What ``arena/NS/agent/status`` carries: the last decision, the model in use and the counters."""
        d, p = self.last, self.policy
        return {"namespace": self.ns, "state": d.state, "reason": d.reason,
                "goal": list(p.goal) if p.goal else None, "action": d.action,
                "cmd": {"linear": d.linear, "angular": d.angular}, "distance_to_goal": d.distance,
                "latency_ms": None if self.latency_ms is None else round(self.latency_ms, 3),
                "pose_source": self.pose_source, "model": p.model.source, "algorithm": p.model.algorithm,
                "model_name": self.active, "model_hash": p.model.hash, "models": list(self.models),
                "commands": self.commands, "rejected_goals": p.rejected_goals, "goal_refusal": p.goal_refusal,
                "rejected_scans": p.rejected_scans, "malformed": MALFORMED.total(), "stalls": self.stalls,
                "return": None if self.returning is None else self.returning.status(),
                "t": time.time()}

    def _publish_status(self) -> None:
        self._status.put(json.dumps(self.status()))
        self.last_status = time.monotonic()

    def stop(self) -> None:
        """Last words: a zero Twist and a final status; then the subscriptions and the token go."""
        self._closing.set()
        self._heart.join(1.0)
        for sub in self._subs:
            sub.undeclare()
        self._select.undeclare()
        with self._lock:
            self._cmd.put(codecs.encode_twist(0.0, 0.0))
            self.last = Decision(0.0, 0.0, "holding", "stopped")
            self._say_decided(self.last, 0.0, 0.0, time.time(), "shutdown", None)
            self._publish_status()
        self._alive.undeclare()


class _Return:
    """A return in progress: the request, and its controller once it steers (at once with ``path``; with
    ``policy`` once the policy stands within its goal radius of the start)."""

    def __init__(self, request: ReturnRequest) -> None:
        self.request = request
        self.controller = GoToPose(request.path, request.pose[2], request.tolerance)
        self.steering = request.controller == "path"

    def status(self) -> dict:
        phase = self.controller.phase if self.steering else "policy"
        return {"controller": self.request.controller, "phase": phase, "pose": list(self.request.pose)}


def run_agent(args: argparse.Namespace) -> int:
    from agent.model_file import check_model, load_model
    from agent.networks import configure_torch_for_cpu
    from domain.task import task_config
    from wire.lifecycle import Shutdown
    from wire.options import zenoh_options
    from wire.session import open_session

    if not (args.max_age > 0 and args.pose_max_age > 0):
        raise ValueError(f"--max-age and --pose-max-age must be > 0, got {args.max_age}, {args.pose_max_age}")
    configure_torch_for_cpu(1)
    names = list(getattr(args, "models", None) or [args.model])
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise ValueError(f"--model {', '.join(twice)} given twice")
    models = {name: load_model(name) for name in names}
    model = models[names[0]]
    rules = {name: m.metadata.get("task", "paper") for name, m in models.items()}
    if len(set(rules.values())) > 1:
        raise ValueError("the models follow different task rules (" + ", ".join(f"{n}: {r}" for n, r in rules.items())
                         + "); one agent drives them all under one")
    bounds = {}
    if getattr(args, "world", None):
        from domain.world import load_world

        bounds = {"goal_bounds": load_world(args.world).bounds}
    task = task_config(rules[names[0]])
    for other in models.values():
        check_model(other, task)
    policy = LivePolicy(model, task, max_age=args.max_age, pose_max_age=args.pose_max_age,
                        use_tracker=args.pose == "tracker", **bounds)
    shutdown = Shutdown()
    session = open_session(zenoh_options(args))
    node = AgentNode(session, policy, args.namespace, args.pose, models)
    if len(models) == 1:
        print(f"ready: {model.algorithm.upper()} model {model.source} driving '{node.ns or '/'}' "
              f"(pose from {args.pose})", flush=True)
    else:
        held = ", ".join(f"{n} ({m.algorithm.upper()})" for n, m in models.items())
        print(f"ready: models {held} driving '{node.ns or '/'}' (pose from {args.pose}); {names[0]} until the "
              f"service selects another on {keys.agent_select(node.ns)}", flush=True)
    try:
        while not shutdown.wait(WATCHDOG_PERIOD):
            node.tick()
    finally:
        node.stop()
        session.close()
    print("stopped", flush=True)
    return 0
