"""The control loop as deployed, for ``bench/pipeline.py --mode deployed``: what the robot feels.

The parts run as ``arena demo`` starts them (:class:`arena.pipeline.Pipeline`): the virtual robot (physics and
odometry at 30 Hz, the 360-beam scan at 5 Hz), the overhead camera rendering its true pose into 1280 x 720 JPEG
frames at 30 Hz, ``arena tracker run --source zenoh`` on those frames and ``arena agent run --pose tracker`` with
the shipped model, on an embedded Zenoh mesh on loopback. The camera is either the robot's own (``arena sim robot
--camera``, ``start_scene``: frames on the robot's physics ticks, as ``arena demo`` runs one robot) or its own
process (``arena sim camera``, ``start_fleet``: its own clock phase, as several robots share one camera). The
benchmark only listens (:class:`Listener`) and plays the evaluation service's part of giving goals: the world's
evaluation goals in turn, the next when one is reached, after a reset to the spawn when the robot collided. What it
measures comes from the agent's ``arena/NS/agent/decision`` (send time, stamps of the pose and scan decided on, time
from the scan's arrival to the send) and the stamps of what it hears itself; every process on one host reads the
same CLOCK_REALTIME, so stamps of one process and send times of another compare.
"""

from __future__ import annotations

import bisect
import json
import math
import os
import random
import tempfile
import threading
import time
from collections import Counter, deque
from dataclasses import dataclass, field
from pathlib import Path

from arena.pipeline import Pipeline, RobotSpec
from bench.pipeline_probe import NS, CpuMeter, FrameCount, count_frames, p95_ms, stats, us
from bench.report import table
from domain.world import load_world
from wire import codecs, keys
from wire.session import open_session
from wire.subscriber import decode_json, subscribe

WORLD, MODEL, FPS = "stage2", "ddqn_stage2", 30.0  # the camera's rate: ``arena sim robot``'s default --fps


class Listener:
    """Everything the benchmark hears, stamped on arrival (``time.time()``)."""

    def __init__(self, session) -> None:
        self.lock = threading.Lock()
        self.frames: list[float] = []                 # capture stamps of the camera's frames
        self.frame_bytes: list[int] = []
        self.poses: list[tuple[float, float]] = []    # (stamp, received) of tracked_pose
        self.scans: list[tuple[float, float]] = []    # (stamp, received)
        self._cmds: deque[tuple[float, tuple[float, float]]] = deque(maxlen=64)  # cmd_vel not yet paired
        self.decisions: list[tuple[dict, float | None]] = []  # (the agent's record, its cmd_vel's arrival)
        self.tracker: list[dict] = []
        self.agent: dict = {}
        self.events: list[dict] = []
        self._subs = [
            session.declare_subscriber(keys.camera_image(), self._on_frame),
            subscribe(session, keys.tracked_pose(NS), codecs.decode_pose_stamped,
                      lambda _k, p: self._add(self.poses, (p.t, time.time()))),
            subscribe(session, keys.scan(NS), codecs.decode_scan, lambda _k, s: self._add(self.scans, (s.t, time.time()))),
            subscribe(session, keys.cmd_vel(NS), codecs.decode_twist, self._on_cmd),
            subscribe(session, keys.agent_decision(NS), decode_json, self._on_decision),
            subscribe(session, keys.tracker_status(NS), decode_json, lambda _k, s: self._add(self.tracker, s)),
            subscribe(session, keys.agent_status(NS), decode_json, self._on_agent),
            subscribe(session, keys.sim_event(NS), decode_json, lambda _k, e: self._add(self.events, e)),
        ]

    def _add(self, into: list, item) -> None:
        with self.lock:
            into.append(item)

    def _on_frame(self, sample) -> None:
        data = sample.payload.to_bytes()
        with self.lock:
            self.frames.append(codecs.header_stamp(data))
            self.frame_bytes.append(len(data))

    def _on_cmd(self, _key, twist: tuple[float, float]) -> None:
        with self.lock:
            self._cmds.append((time.time(), twist))

    def _on_decision(self, _key, record: dict) -> None:
        """Paired with the oldest unpaired cmd_vel that carried its twist: the agent sends each cmd_vel before its
        decision, from one session, so they arrive in that order (one not heard is skipped)."""
        twist = (record.get("linear"), record.get("angular"))
        with self.lock:
            match = next((i for i, (_, sent) in enumerate(self._cmds) if sent == twist), None)
            arrival = self._cmds[match][0] if match is not None else None
            if match is not None:
                for _ in range(match + 1):
                    self._cmds.popleft()
            self.decisions.append((record, arrival))

    def _on_agent(self, _key, status: dict) -> None:
        with self.lock:
            self.agent = status

    def close(self) -> None:
        for sub in self._subs:
            sub.undeclare()


class Goals:
    """The evaluation goals in turn: the next once the agent says it reached one; after a collision (or leaving
    the arena) the robot is reset to the spawn first, as the evaluation service does between trials."""

    def __init__(self, session, listener: Listener) -> None:
        world = load_world(WORLD)
        self.session, self.listener = session, listener
        self.goals, self.spawn = list(world.evaluation_goals), (world.spawn.x, world.spawn.y, world.spawn.yaw)
        self.pub = session.declare_publisher(keys.goal_pose(NS))
        self.index, self.reached, self.resets, self._seen_events = 0, 0, 0, 0
        self._sent_at = -1.0

    @property
    def goal(self) -> tuple[float, float]:
        return tuple(self.goals[self.index % len(self.goals)])

    def follow(self) -> None:
        """One look at what the agent and the robot say; call a few times a second."""
        with self.listener.lock:
            status, events = dict(self.listener.agent), self.listener.events[self._seen_events:]
            self._seen_events += len(events)
        if any(e.get("type") in ("collision", "out_of_bounds") for e in events):
            replies = list(self.session.get(keys.sim_reset(NS), payload=json.dumps(dict(zip("xy", self.spawn[:2]),
                                                                                     yaw=self.spawn[2])), timeout=5.0))
            if not replies or not json.loads(replies[0].ok.payload.to_bytes()).get("ok"):
                raise RuntimeError(f"the virtual robot did not reset: {replies}")
            self.resets += 1
            self._next()
        elif status.get("reason") == "goal reached" and status.get("goal") == list(self.goal):
            self.reached += 1
            self._next()
        elif status.get("goal") != list(self.goal) and time.monotonic() - self._sent_at > 0.5:
            self._send()  # not taken yet (the mesh forming), or lost

    def _next(self) -> None:
        self.index += 1
        self._send()

    def _send(self) -> None:
        self.pub.put(codecs.encode_pose_stamped(*self.goal, 0.0, time.time(), "map"))
        self._sent_at = time.monotonic()


@dataclass
class Deployed:
    """What one deployed run measured (seconds unless named otherwise)."""

    scan_in_agent: list[float]     # scan's arrival at the agent -> its cmd_vel sent
    scan_age: list[float]          # scan's stamp -> cmd_vel sent
    pose_age: list[float]          # capture stamp of the pose decided on -> cmd_vel sent
    pose_behind: list[float]       # capture stamp of that pose -> the scan's stamp
    frame_to_cmd: list[float]      # capture stamp of that pose's frame -> cmd_vel received (the benchmark)
    pose_transit: list[float]      # that pose's capture -> its tracked_pose received by the benchmark
    pose_wait: list[float]         # that tracked_pose received -> cmd_vel sent
    scan_pickup: list[float]       # scan stamp -> scan received by the benchmark (clock check)
    newer_pose: int                # decisions on a pose while a newer one had arrived > 1 ms before the send
    same_tick: int                 # decisions whose scan left on the same physics tick as a frame not yet tracked
    unpaired: int                  # decisions whose cmd_vel the benchmark did not hear
    by_trigger: Counter = field(default_factory=Counter)  # every command in the window: (trigger, state)
    frames: FrameCount | None = None
    cpu: dict[str, float] = field(default_factory=dict)  # CPU seconds per process over the window
    seconds: float = 0.0
    goals_reached: int = 0
    resets: int = 0
    jpeg_kib: float = 0.0
    load: float = 0.0


CAMERAS = {"robot": "the camera in the robot's process", "own": "the camera as its own process"}


def measure(seconds: float, warmup: float, camera: str = "robot") -> Deployed:
    """Start the parts, drive for ``warmup`` s after the agent first drives, then measure ``seconds`` s.
    ``camera``: ``robot`` renders in the robot's process on its physics ticks (``arena sim robot --camera``, as
    ``arena demo`` runs one robot); ``own`` is ``arena sim camera``, its own process and clock phase, rendering the
    robot's truth from ``arena/NS/sim/truth`` (as several robots share one camera)."""
    os.environ["ARENA_ZENOH_PORT"] = str(random.randrange(40000, 50000, 20))  # a mesh of this run's own
    load = os.getloadavg()[0]
    with tempfile.TemporaryDirectory(prefix="bench-deployed-") as tmp, Pipeline(data_dir=Path(tmp)) as pipe:
        session = open_session()
        listener = Listener(session)
        if camera == "robot":
            pipe.start_scene(WORLD)
        else:
            pipe.start_fleet(WORLD, [RobotSpec(NS, 0)])
        pipe.start_agent(MODEL, pose="tracker")
        goals = Goals(session, listener)
        deadline = time.monotonic() + 60
        while not any(d.get("state") == "driving" for d, _ in list(listener.decisions)):
            if time.monotonic() > deadline:
                raise RuntimeError(f"the agent never drove: {listener.agent}")
            pipe.check_alive()
            goals.follow()
            time.sleep(0.05)
        cpu = CpuMeter([child for name, child in pipe.live.items() if name != "serve"])
        end_warmup = time.time() + warmup
        while time.time() < end_warmup:
            goals.follow()
            time.sleep(0.05)
        start, reached, resets = time.time(), goals.reached, goals.resets
        cpu.start()
        while time.time() < start + seconds:
            pipe.check_alive()
            goals.follow()
            time.sleep(0.05)
        end = time.time()
        cpu.stop()
        time.sleep(0.5)  # the window's last statuses and commands come in
        listener.close()
        session.close()
    run = analyse(listener, start, end)
    run.cpu, run.seconds, run.load = cpu.used, end - start, load
    run.goals_reached, run.resets = goals.reached - reached, goals.resets - resets
    return run


def analyse(heard: Listener, start: float, end: float) -> Deployed:
    pose_arrival = {us(stamp): received for stamp, received in heard.poses}
    pose_stamps = sorted(heard.poses)
    frames = {us(t) for t in heard.frames}
    run = Deployed([], [], [], [], [], [], [], [], 0, 0, 0)
    for record, cmd_arrival in heard.decisions:
        sent = record["t"]
        if not start <= sent <= end:
            continue
        run.by_trigger[(record["trigger"], record["state"])] += 1
        if record["trigger"] != "scan" or record["state"] != "driving":
            continue
        pose, scan = record["pose_stamp"], record["scan_stamp"]
        run.scan_in_agent.append(record["latency_ms"] / 1e3)
        run.scan_age.append(sent - scan)
        run.pose_age.append(sent - pose)
        run.pose_behind.append(scan - pose)
        if cmd_arrival is None:
            run.unpaired += 1
        else:
            run.frame_to_cmd.append(cmd_arrival - pose)
        arrived = pose_arrival.get(us(pose))
        if arrived is not None:
            run.pose_transit.append(arrived - pose)
            run.pose_wait.append(sent - arrived)
        later = pose_stamps[bisect.bisect_right(pose_stamps, (pose, math.inf)):]
        run.newer_pose += any(received < sent - 1e-3 for _, received in later)
        run.same_tick += us(scan) in frames and us(pose) < us(scan)
    run.scan_pickup = [received - stamp for stamp, received in heard.scans if start <= stamp <= end]
    run.frames = count_frames(heard.tracker, heard.frames, [s for s, _ in heard.poses], start, end)
    run.jpeg_kib = sorted(heard.frame_bytes)[len(heard.frame_bytes) // 2] / 1024 if heard.frame_bytes else 0.0
    return run


SCAN_TARGET_MS = 5.0  # scan -> cmd_vel, p95
POSE_MARGIN_MS = 10.0  # the pose's age when cmd_vel leaves, p95: one camera period + this


def verdicts(run: Deployed) -> str:
    pose_target = 1e3 / FPS + POSE_MARGIN_MS
    scan_p95, pose_p95 = p95_ms(run.scan_in_agent), p95_ms(run.pose_age)
    return (f"scan -> cmd_vel p95 {scan_p95:.2f} ms, target <= {SCAN_TARGET_MS:g} ms: "
            f"{'met' if scan_p95 <= SCAN_TARGET_MS else 'NOT met'}; the pose's age when cmd_vel leaves p95 "
            f"{pose_p95:.2f} ms, target <= one camera period + {POSE_MARGIN_MS:g} ms = {pose_target:.1f} ms: "
            f"{'met' if pose_p95 <= pose_target else 'NOT met'}")


def report(runs: dict[str, Deployed], seconds: float, settle: float) -> str:
    """``runs``: by camera (:data:`CAMERAS`), in the order they ran."""
    rows = [("scan arrived at the agent -> cmd_vel sent", "scan_in_agent"),
            ("scan's stamp -> cmd_vel sent: the scan's age", "scan_age"),
            ("frame captured -> cmd_vel sent: the age of the pose decided on", "pose_age"),
            ("... of it: frame captured -> the scan's stamp (how much older the pose is)", "pose_behind"),
            ("... of it: frame captured -> its tracked_pose received", "pose_transit"),
            ("... of it: tracked_pose received -> cmd_vel sent (the pose waits for a scan)", "pose_wait"),
            ("frame captured -> cmd_vel received (the benchmark, where the robot hears it)", "frame_to_cmd"),
            ("clock check: scan's stamp -> scan received by the benchmark", "scan_pickup")]
    headers = [""] + [f"{camera}: {what}" for camera in runs for what in ("median (ms)", "p95 (ms)", "p99 (ms)", "n")]
    cells = [[label, *(c for run in runs.values() for c in stats(getattr(run, name)))] for label, name in rows]
    parts = []
    for camera, run in runs.items():
        commands = ", ".join(f"{n} {trigger} ({state})" for (trigger, state), n in sorted(run.by_trigger.items()))
        cpu = ", ".join(f"{name} {100 * used / run.seconds:.0f} %" for name, used in run.cpu.items())
        parts.append(
            f"**{camera}** ({CAMERAS[camera]}; load average {run.load:.2f} at its start on {os.cpu_count()} cores "
            f"shared with other work): {len(run.pose_age)} commands sent on a scan while driving in "
            f"{run.seconds:.0f} s, {run.goals_reached} goals reached, {run.resets} resets after a collision; every "
            f"command in the window: {commands}. Frames: {run.frames.describe()} {run.same_tick} decisions had a "
            f"frame of their scan's own tick not yet tracked, {run.newer_pose} were made on a pose while a newer one "
            f"had arrived here more than 1 ms before the send, for {run.unpaired} the benchmark heard no cmd_vel to "
            f"pair. CPU over the window (user + system, share of one core): {cpu}. Targets: {verdicts(run)}.")
    period = 1e3 / FPS
    cameras = ",".join(runs)
    return "\n\n".join([
        "## The control loop as deployed, on loopback (`bench/pipeline.py --mode deployed`)",
        f"What the robot feels. The parts run as `arena demo` starts them: the virtual robot in {WORLD} (`arena sim "
        f"robot`: physics and odometry at 30 Hz, the 360-beam scan at 5 Hz), the overhead camera rendering its true "
        f"pose at {FPS:g} Hz (1280 x 720, JPEG quality 90, median {next(iter(runs.values())).jpeg_kib:.0f} KiB), "
        f"`arena tracker run --source zenoh` and `arena agent run --pose tracker` with the shipped `{MODEL}`, on an "
        f"embedded Zenoh mesh on loopback. Two cameras are compared: *robot*, `arena sim robot --camera` as `arena "
        f"demo` runs one robot, renders on the robot's physics ticks, just after the scan of a scan tick is sent; "
        f"*own*, `arena sim camera` (as several robots share one camera), renders the truth from "
        f"`arena/NS/sim/truth` on its own clock phase, as a lab camera runs on its own clock. The benchmark only "
        f"listens, and gives goals as the evaluation service would: the world's evaluation goals in turn, after a "
        f"reset to the spawn when the robot collided. Per cmd_vel the agent says on `arena/NS/agent/decision` when "
        f"it sent it and the stamps of the pose (its frame's capture time) and the scan it decided on; all processes "
        f"share the host's CLOCK_REALTIME, so those compare directly (clock check row: a scan's stamp to its "
        f"arrival here: the virtual robot's tick -> scan out and one transfer). Figures over the commands the agent "
        f"sent on a scan while driving, {seconds:g} s each after {settle:g} s of driving.",
        table(headers, cells),
        *parts,
        f"Where the pose's age goes. With the *robot* camera the pose's frame is one camera period ({period:.1f} ms) "
        f"older than the scan (row frame captured -> the scan's stamp; two periods where the previous frame was "
        f"dropped or not yet tracked), as the frame of the scan's own tick is rendered after it; the rest is the "
        f"scan's age, of which the agent's own part is the first row and the virtual robot's the clock check row. "
        f"The frame's path (render, JPEG, tracker) is shorter than a period and does not enter it, so there the "
        f"pose target comes down to the scan's age p95 <= {POSE_MARGIN_MS:g} ms; and the robot renders and JPEG-encodes "
        f"that frame just as the agent decides on the scan, on the same 2 cores as the tracker, so the agent's own "
        f"time (first row) is longer there. With its *own* camera the offset of the frames to the scans is set by "
        f"when the two processes started and stays for the run (row frame captured -> the scan's stamp), anywhere "
        f"from 0 to one period: one run samples one offset, where a lab camera's clock drifts through all of them.",
        f"Command: `.venv/bin/python bench/pipeline.py --mode deployed --camera {cameras} --seconds {seconds:g} "
        f"--settle {settle:g}`",
    ])
