"""The trial runner: sends a goal, follows the robot over Zenoh, ends the trial by the paper's rules.

Starting a trial publishes the goal to the robot's agent and starts the clock. Every pose (the decisive
source and the other one), scan, command and (thinned) overhead camera frame (:mod:`evaluation.camera`) that
follows is recorded for the trial; the first of
success, collision (footprint on the world's geometry, stall, scan or out of the arena) and timeout ends it
(:mod:`evaluation.outcomes`, applied by :class:`evaluation.trial_watch.TrialWatch`), and the agent is told to
stop. When the tracker loses the robot or no pose came for ``pose_timeout`` the robot holds (its agent sees
the same) and the trial pauses, its clock stopped (:mod:`evaluation.trial_pause`); it is interrupted, not
continued, when that lasts ``pause_limit``, or when the agent's liveliness token disappears. With ``sim`` the runner resets the
virtual robot to its spawn (with seeded jitter) before each trial and starts the session's next planned
trial after each valid one, so a session runs unattended; otherwise an operator confirms the robot is back
at the start before each trial. Before the goal of a trial of a session of several models goes out, the
agent is told which model drives it and must confirm it (``arena/NS/agent/select``; its hash is checked
against the session's where it names one). Each robot namespace runs independently. Each trial stores the
battery voltage it starts and ends at; a low battery warns and then pauses the robot's sessions
(:mod:`evaluation.battery`); an emergency stop (:meth:`Runner.emergency_stop`) zeroes the robot's velocity
itself (:mod:`evaluation.estop`), aborts its trial and pauses its sessions (:mod:`evaluation.session_pause`).

Threads: Zenoh callbacks decide under one lock (microseconds of work); the database is written by
:class:`evaluation.trial_writer.TrialWriter`; a watchdog notices missing poses; resets and follow-up
trials run on a small pool.

Start-up order matters: everything the callbacks use exists before the bus declares its subscribers
(:meth:`RobotBus.start`, last), because the agents' liveliness history is delivered at once, and a
rejoining agent must get its stop. Only followed namespaces (:mod:`evaluation.namespaces`) reach the
callbacks; their states are kept in an LRU map of at most ``max_robots``, and the sessions' namespaces are
read from the store every ``session_refresh`` seconds (and on each trial request), so a robot of a session
created a moment ago is followed.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from concurrent.futures import Future, ThreadPoolExecutor
from pathlib import Path
from typing import Any

import zenoh

from domain.world import World
from evaluation.battery import BatteryMonitor
from evaluation.camera import CameraRecorder
from evaluation.estop import ZeroTwistHold
from evaluation.live_hub import LiveHub
from evaluation.models import Outcome
from evaluation.namespaces import LruMap, TrackedNamespaces
from evaluation.outcomes import (
    AGENT_GONE,
    EMERGENCY_STOP,
    NO_POSE,
    OPERATOR_ABORT,
    SERVICE_STOPPED,
    TRACKING_LOST,
    Ending,
)
from evaluation.pose_trust import Accepted
from evaluation.return_drive import NoRoute, ReturnTrip, not_at_start
from evaluation.robot_link import ResetError, RobotBus, SelectError
from evaluation.robot_state import RobotState, Seen, jittered_spawn
from evaluation.runner_config import RunnerConfig
from evaluation.runner_protocol import RunnerError
from evaluation.schemas import COUNTED, Message, Pose, Sample, SessionOut, Slot, StopOut, TrialOut
from evaluation.session_pause import BATTERY_LOW, SessionPauses
from evaluation.session_pause import EMERGENCY_STOP as STOPPED
from evaluation.store import Store
from evaluation.trial_watch import TrialWatch
from evaluation.trial_writer import TrialWriter
from evaluation.worlds import find_world
from wire import codecs, keys
from wire.session import ZenohOptions, open_session

log = logging.getLogger(__name__)

FINISH_WAIT = 10.0  # s an abort waits for the trial to be closed in the store
FIRST_HEARD_WAIT = 1.0  # s a trial request waits for a robot followed only now to be heard


class Runner:
    """Implements :class:`evaluation.runner_protocol.TrialRunner`; owns (and closes) ``session``."""

    def __init__(self, store: Store, session: zenoh.Session, config: RunnerConfig | None = None,
                 worlds_dir: Path | None = None) -> None:
        self.store, self.session, self.config, self.worlds_dir = store, session, config or RunnerConfig(), worlds_dir
        camera_key = keys.camera_image(self.config.camera)
        self.hub = LiveHub(max_rate=self.config.live_rate, max_robots=self.config.max_robots, camera=camera_key,
                           recording=self.config.record_camera)
        self.writer = TrialWriter(store, self.config.flush_interval)
        self.camera = CameraRecorder(self.writer, self.config.record_camera, int(self.config.camera_cap_mb * 1e6))
        self._cond = threading.Condition()  # guards every RobotState; notified on each decisive pose
        self.namespaces = TrackedNamespaces(self.config.robots)
        self.namespaces.set_sessions(store.session_namespaces())
        self._robots: LruMap[RobotState] = LruMap(self.config.max_robots, RobotState.idle, self.hub.forget)
        self._closing: dict[int, Future] = {}  # trials ended here and not yet closed in the store
        self._stopping = threading.Event()
        self._pool = ThreadPoolExecutor(max_workers=4, thread_name_prefix="trial-start")
        self.batteries = BatteryMonitor(self.config.battery)
        self.pauses = SessionPauses(store)
        self.estop = ZeroTwistHold(session, self.config.estop_hold)
        self.bus = RobotBus(session, self, self.namespaces.admits, camera=camera_key)
        self._watchdog = threading.Thread(target=self._watch_poses, name="pose-watchdog", daemon=True)
        self._watchdog.start()
        self.bus.start()  # last: its callbacks start at once and use all of the above

    def _robot(self, ns: str, ask_alive: bool = True) -> RobotState:
        """The state of a followed robot, now the most recently heard; a new one (first heard, or forgotten
        as idle) asks whether its agent is alive, whose announcement it may have missed."""
        robot, new = self._robots.touch(ns, lambda: RobotState(ns))
        if new and ask_alive:
            self.bus.query_alive(ns)
        return robot

    def track(self, ns: str, wait: float = 0.0) -> None:
        """Follow robot ``ns`` from now on (a session names it); its agent's liveliness is asked for. With
        ``wait``, a robot not heard yet gets up to that many seconds to be found alive and send a pose, so a
        trial request for a session created a moment ago need not be refused."""
        ns = keys.check_namespace(ns)
        newly = self.namespaces.track(ns)
        with self._cond:
            heard = ns in self._robots
        if heard and not newly:
            return
        if not wait:
            if newly:
                self.bus.query_alive(ns)
            return
        self.bus.query_alive(ns, timeout=wait)
        with self._cond:
            self._cond.wait_for(lambda: (r := self._robots.get(ns)) is not None and self.config.pose_source in r.poses,
                                wait)

    def _refresh_sessions(self) -> None:
        for ns in self.namespaces.set_sessions(self.store.session_namespaces()):
            self.bus.query_alive(ns)

    # --- what the robots say (Zenoh threads) -----------------------------------------------------------

    def on_pose(self, ns: str, source: str, x: float, y: float, yaw: float, t: float) -> None:
        decisive, received = source == self.config.pose_source, time.monotonic()
        with self._cond:
            robot = self._robot(ns)
            watch = robot.watch
            if watch is not None and t >= watch.t0:
                why = watch.refuse(source, x, y, yaw, t, received)
                if why is not None:
                    if watch.n_refused == 1:
                        log.warning("trial %d: %s pose of '%s' refused: %s (further ones are counted in the "
                                    "trial's event log)", watch.trial_id, source, robot.name, why)
                    return
                self.writer.sample(watch.trial_id, Sample(t, x, y, yaw, source))
            robot.poses[source] = Seen(x, y, yaw, t, received)
            if not decisive:
                return
            if robot.trip is not None:
                robot.trip.on_pose(x, y, yaw, t)
                self.hub.returning(ns, robot.trip.status())
            if watch is not None and watch.paused and not (source == "tracker" and robot.tracker_state == "lost"):
                self._resume(robot, received)
            ending = watch.on_pose(x, y, t, received) if watch is not None else None
            self.hub.pose(ns, source, t, x, y, yaw, watch.live() if watch is not None else None)
            if ending is not None:
                self._end(robot, ending, detail=watch.end_detail(ending))
            self._cond.notify_all()

    def on_scan(self, ns: str, scan: codecs.Scan, raw: bytes) -> None:
        with self._cond:
            robot = self._robot(ns)
            watch = robot.watch
            if watch is not None and scan.t >= watch.t0:
                self.writer.message(watch.trial_id, Message(scan.t, "scan", codecs.LASER_SCAN, raw))
                ending = watch.on_scan(scan.ranges, scan.t, scan.range_min, scan.range_max)
                if ending is not None:
                    self._end(robot, ending, detail={"nearest_range": watch.nearest})
            self.hub.scan(ns, scan)

    def on_command(self, ns: str, twist: tuple[float, float], raw: bytes) -> None:
        with self._cond:
            watch = self._robot(ns).watch
            if watch is not None:
                watch.on_command(*twist)
                self.writer.message(watch.trial_id, Message(watch.last_t, "cmd_vel", codecs.TWIST, raw))

    def on_agent_status(self, ns: str, status: dict[str, Any]) -> None:
        models = status.get("models")
        with self._cond:
            self._robot(ns).agent_models = tuple(m for m in models if isinstance(m, str)) if isinstance(models, list) else ()
            self.hub.agent(ns, status=status)
            watch = self._robots[ns].watch if ns in self._robots else None
            if watch is not None and status.get("reason") == "stalled":
                # The agent stalled and dropped its goal (agent.live_node); the trial still runs: send it again.
                goal = self.bus.publish_goal(ns, watch.trial.goal.x, watch.trial.goal.y, watch.t0)
                self.writer.message(watch.trial_id, Message(watch.last_t, "goal_pose", codecs.POSE_STAMPED, goal))

    def on_tracker_status(self, ns: str, status: dict[str, Any]) -> None:
        with self._cond:
            robot = self._robot(ns)
            robot.tracker_state = status.get("state") if isinstance(status.get("state"), str) else None
            self.hub.tracker(ns, status)
            if robot.tracker_state == "lost" and robot.watch is not None and self.config.pose_source == "tracker":
                self._pause(robot, TRACKING_LOST.reason)

    def on_agent_alive(self, ns: str, alive: bool, announced: bool = True) -> None:
        """``announced``: the token came or went just now (or is the liveliness history at start-up); False:
        it was found by asking, on a robot followed only now, which no trial of this service has driven."""
        with self._cond:
            robot = self._robot(ns, ask_alive=False)
            robot.agent_alive = alive
            self.hub.agent(ns, alive=alive)
            if not alive and robot.trip is not None:
                robot.trip.stop(f"the agent went away (liveliness token {keys.agent_alive(ns)} disappeared)")
                self._cond.notify_all()
            if not alive and robot.watch is not None:
                self._interrupt(robot, AGENT_GONE, f"the agent of '{robot.name}' went away (liveliness token "
                                f"{keys.agent_alive(ns)} disappeared)")
            elif alive and announced and robot.watch is None and not robot.starting:
                # (Re)joined, e.g. after a router restart: a stop sent while its link was down never arrived,
                # and it would drive on to the goal of a trial that has ended.
                self.bus.send_stop(ns)

    def on_sim_event(self, ns: str, event: dict[str, Any]) -> None:
        if event.get("type") == "reset" and isinstance(event.get("t"), (int, float)):
            with self._cond:
                robot = self._robot(ns)
                robot.reset_t, robot.halted = float(event["t"]), ""
                self._cond.notify_all()
        elif event.get("type") in ("collision", "out_of_bounds"):
            with self._cond:
                robot = self._robot(ns)
                robot.halted = event["type"]  # the virtual robot stands until reset: it cannot drive back
                if robot.trip is not None:
                    robot.trip.stop(f"the virtual robot stopped on {robot.halted} and stays until reset")
                    self._cond.notify_all()

    def on_battery(self, ns: str, battery: codecs.Battery) -> None:
        with self._cond:
            robot = self._robot(ns)
            crossed, status = self.batteries.update(ns, battery)
            self.hub.battery(ns, status)
            session_id = robot.watch.trial.session_id if robot.watch is not None else None
            volts = self.batteries.voltage(ns)
        if crossed in ("warn", "pause"):
            try:
                self._pool.submit(self._battery_low, ns, crossed, volts, session_id)
            except RuntimeError:  # the runner closed meanwhile
                pass

    def _battery_low(self, ns: str, level: str, volts: float, session_id: int | None) -> None:
        """Log the warning (in the running trial's session, else the robot's newest unfinished one), or pause the
        robot's sessions (the running trial finishes; none starts after it)."""
        rules = self.config.battery
        detail = {"namespace": ns, "voltage": round(volts, 3), "warn_voltage": rules.warn_voltage,
                  "pause_voltage": rules.pause_voltage}
        if level == "warn":
            log.warning("robot '%s': battery at %.3f V, under %g V", ns or "/", volts, rules.warn_voltage)
            if session_id is None:
                open_ = [s.id for s in self.store.list_sessions() if s.robot_namespace == ns and s.next_slot]
                session_id = open_[-1] if open_ else None
            self.store.add_event("battery_warning", "runner", session_id=session_id, detail=detail)
        else:
            paused = self.pauses.pause([ns], BATTERY_LOW, "runner", detail)
            log.warning("robot '%s': battery at %.3f V, under %g V: sessions %s paused", ns or "/", volts,
                        rules.pause_voltage, paused)

    def on_camera(self, raw: bytes, t: float) -> None:
        """A frame of the overhead camera: the live view's newest, and its share for each running trial
        (handed over outside the lock: the writer drops a frame that comes after its trial's end)."""
        self.hub.camera(raw, t)
        with self._cond:
            running = {r.watch.trial_id: r.watch.t0 for r in self._robots.values() if r.watch is not None}
        self.camera.offer(running, raw, t)

    def _watch_poses(self) -> None:
        """Pause trials whose robot has not been seen for ``pose_timeout`` (wall-clock seconds); interrupt
        those paused for longer than ``pause_limit``."""
        source, limit, pause_limit = self.config.pose_source, self.config.pose_timeout, self.config.pause_limit
        refreshed, failing = time.monotonic(), False
        while not self._stopping.wait(min(0.05, limit / 5)):
            if time.monotonic() - refreshed >= self.config.session_refresh:
                refreshed = time.monotonic()
                try:
                    self._refresh_sessions()
                    failing = False
                except Exception:  # the store may be busy or gone for a while; the next round tries again
                    if not failing:
                        log.exception("reading the sessions' robot namespaces failed (retried quietly)")
                    failing = True
            with self._cond:
                for robot in [r for r in self._robots.values() if r.trip is not None and not r.trip.finished]:
                    seen = robot.poses.get(source)
                    robot.trip.on_unseen(time.monotonic() - seen.received if seen else math.inf,
                                         source == "tracker" and robot.tracker_state == "lost")
                    if robot.trip.finished:
                        self._cond.notify_all()
                for robot in [r for r in self._robots.values() if r.watch is not None]:
                    seen = robot.poses.get(source)
                    now = time.monotonic()
                    age = now - seen.received if seen else math.inf
                    if age > limit:
                        self._pause(robot, NO_POSE.reason)
                    if robot.watch.pauses.wall_paused(now) > pause_limit:
                        lost = source == "tracker" and robot.tracker_state == "lost"
                        what = f"the tracker lost '{robot.name}'" if lost else f"no {source} pose of '{robot.name}'"
                        self._interrupt(robot, TRACKING_LOST if lost else NO_POSE,
                                        f"{what} for {age:.2f} s (paused after {limit} s, limit {pause_limit} s)")

    # --- pausing a trial (under the lock) --------------------------------------------------------------

    def _pause(self, robot: RobotState, why: str) -> None:
        """The robot holds (its agent sees the same stale input): stop the trial's clock, don't end it."""
        watch = robot.watch
        if watch.paused:
            return
        pause = watch.pause(why, time.monotonic())
        log.warning("trial %d paused at %.1f s: %s (interrupted after %s s)", watch.trial_id, pause.at, why,
                    self.config.pause_limit)
        self.hub.trial(robot.ns, watch.status())

    def _resume(self, robot: RobotState, received: float) -> None:
        watch = robot.watch
        pause = watch.resume(received)
        log.info("trial %d resumed after a pause of %.2f s (%.2f s of wall clock)", watch.trial_id, pause.length,
                 pause.wall)
        self.hub.trial(robot.ns, watch.status())

    # --- ending a trial (under the lock) ---------------------------------------------------------------

    def _interrupt(self, robot: RobotState, ending: Ending, why: str) -> Future:
        return self._end(robot, ending, detail={"note": why}, events=[("trial_interrupted", {"reason": why})])

    def _end(self, robot: RobotState, ending: Ending, *, actor: str = "runner", detail: dict | None = None,
             events: list | None = None) -> Future:
        """Stop the robot and queue the trial's closing behind its samples; the future holds the trial."""
        watch, robot.watch = robot.watch, None
        watch.ending = ending
        self.bus.send_stop(robot.ns)
        doubted, counts = watch.trust_events()
        done = self.writer.finish(watch.trial_id, ending.outcome, actor=actor,
                                  metrics={**watch.metrics(), "battery_end": self.batteries.voltage(robot.ns)},
                                  detail={"reason": ending.reason, **counts, **(detail or {})},
                                  events=doubted + (events or []))
        self._closing[watch.trial_id] = done
        status = watch.status()
        self.hub.trial(robot.ns, status)
        self.bus.publish_trial_event({"type": "trial_finished", "ns": robot.ns, **status})
        done.add_done_callback(lambda f: self._closed(watch, f))
        return done

    def _closed(self, watch: TrialWatch, done: Future) -> None:
        """The store closed the trial (writer thread): in simulation, go on with the session's plan."""
        with self._cond:
            self._closing.pop(watch.trial_id, None)
        if done.exception() is not None or self._stopping.is_set():
            return
        if (watch.sim or self.config.drives_back) and self.config.auto_continue and watch.ending.outcome in COUNTED:
            try:
                self._pool.submit(self._continue, watch.trial.session_id)
            except RuntimeError:  # the runner closed meanwhile
                pass

    def _continue(self, session_id: int) -> None:
        session = self.store.get_session(session_id)
        if session.next_slot is None:
            log.info("session %d has run its whole plan (%d trials)", session_id, session.trials_planned)
        try:
            if session.next_slot is None:
                if self.config.drives_back:  # ready for the next session
                    self.return_to_start(session)
                return
            self._start(session, session.next_slot, "runner", drive_back=self.config.drives_back)
        except Exception as exc:  # the chain stops here; the log says why
            log.warning("session %d: next trial not started: %s", session_id, exc)
            self.store.add_event("autorun_stopped", "runner", session_id=session_id, detail={"error": str(exc)})

    # --- the API's requests (worker threads) -------------------------------------------------------------

    def start_trial(self, session: SessionOut, slot: Slot, operator: str) -> TrialOut:
        self.track(session.robot_namespace, FIRST_HEARD_WAIT)
        return self._start(session, slot, operator or "operator")

    def abort_trial(self, trial: TrialOut, operator: str, reason: str) -> None:
        ns = self.store.get_session(trial.session_id).robot_namespace
        with self._cond:
            robot = self._robot(ns)
            if robot.watch is not None and robot.watch.trial_id == trial.id:
                done = self._end(robot, OPERATOR_ABORT, actor=operator or "operator", detail={"note": reason})
            elif robot.starting:
                raise RunnerError(f"robot '{robot.name}' is starting a trial; abort again in a moment")
            else:
                done = self._closing.get(trial.id)  # ended a moment ago: its own outcome stands
        if done is not None:
            done.result(FINISH_WAIT)
            return
        if self.store.get_trial(trial.id).outcome is None:  # not followed here (e.g. left over): close it anyway
            self.bus.send_stop(ns)
            self.store.finish_trial(trial.id, Outcome.aborted, actor=operator or "operator",
                                    reason=OPERATOR_ABORT.reason, note=reason)

    def confirm_at_start(self, session: SessionOut, operator: str) -> None:
        if self.config.teleports:
            return  # the runner puts virtual robots at the start itself
        self.track(session.robot_namespace, FIRST_HEARD_WAIT)
        spawn = self._world(session).spawn
        with self._cond:
            robot = self._robot(session.robot_namespace)
            if robot.watch is not None:
                raise RunnerError(f"robot '{robot.name}' is running trial {robot.watch.trial_id}")
            seen = robot.fresh_pose(self.config.pose_source, self.config.pose_timeout)
            off = math.hypot(seen.x - spawn.x, seen.y - spawn.y)
            if off > self.config.start_tolerance:
                raise RunnerError(f"the {self.config.pose_source} sees '{robot.name}' at ({seen.x:.2f}, "
                                  f"{seen.y:.2f}), {off:.2f} m from the start ({spawn.x}, {spawn.y}); place it "
                                  f"within {self.config.start_tolerance} m")
            robot.confirmed = True

    def emergency_stop(self, namespace: str | None, operator: str, reason: str) -> StopOut:
        """Zero velocity to the robot (None: every robot the service knows) at once and for ``estop_hold``
        seconds, its agent told to stop, its running trial aborted (reason ``emergency_stop``) and its
        sessions paused until an operator resumes them."""
        if namespace is not None:
            targets = [keys.check_namespace(namespace)]
        else:  # every robot heard, configured or named by a session
            stored = self.store.session_namespaces()
            with self._cond:
                targets = sorted(set(self._robots) | set(self.config.robots) | stored)
        self.estop.hold(targets)  # first: nothing below may delay the zero Twists
        with self._cond:
            self.pauses.stopped(targets)
            for ns in targets:
                self.bus.send_stop(ns)
            running = [r for r in self._robots.values() if r.ns in targets and r.watch is not None]
            trials = [r.watch.trial_id for r in running]
            done = [self._end(r, EMERGENCY_STOP, actor=operator or "operator", detail={"note": reason})
                    for r in running]
        paused = self.pauses.pause(None if namespace is None else targets, STOPPED, operator or "operator",
                                   {"reason": reason, "namespaces": targets, "trials_aborted": trials})
        for future in done:
            future.result(FINISH_WAIT)
        log.warning("emergency stop of %s by %s: trials %s aborted, sessions %s paused",
                    [ns or "/" for ns in targets], operator or "operator", trials, paused)
        return StopOut(namespaces=targets, trials_aborted=trials, sessions_paused=paused, hold_s=self.estop.hold_s)

    def resume_session(self, session: SessionOut, operator: str, note: str) -> SessionOut:
        """Let a paused session run again; refused while its robot's battery is under the pause voltage."""
        ns = session.robot_namespace
        with self._cond:
            voltage = self.batteries.voltage(ns)
        floor = self.config.battery.pause_voltage
        if voltage is not None and voltage < floor:
            raise RunnerError(f"robot '{ns or '/'}' battery is at {voltage:.2f} V, under the pause voltage "
                              f"{floor:g} V: swap or charge the battery first")
        resumed = self.pauses.resume(session, operator, note)
        self.estop.release(ns)
        return resumed

    def request_return(self, session: SessionOut) -> None:
        """An operator asks for a drive back now (the API's worker thread: returns at once)."""
        if not self.config.drives_back:
            raise RunnerError("this service does not drive robots back; start it with --return-to-start (or --sim "
                              "--no-teleport)")
        with self._cond:
            self._robot(session.robot_namespace).check_idle(self.config.pose_source)
        self._pool.submit(self._requested_return, session)

    def _requested_return(self, session: SessionOut) -> None:
        try:
            self.return_to_start(session)
        except Exception as exc:  # logged as return_stopped where it was a drive; the log says the rest
            log.warning("session %d: drive back not done: %s", session.id, exc)

    def return_to_start(self, session: SessionOut) -> None:
        """Drive the session's robot back to the start now (returns once it is there; RunnerError if not)."""
        world = self._world(session)
        with self._cond:
            robot = self._robot(session.robot_namespace)
            robot.check_idle(self.config.pose_source)
            robot.starting = True
        try:
            self._drive_back(robot, world, session)
        finally:
            with self._cond:
                robot.starting = False

    def close(self) -> None:
        self._stopping.set()
        self._pool.shutdown(wait=True, cancel_futures=True)
        self._watchdog.join()
        with self._cond:
            pending = [self._interrupt(r, SERVICE_STOPPED, "the service stopped while the trial was running")
                       for r in self._robots.values() if r.watch is not None]
            pending += list(self._closing.values())
        for done in pending:
            try:
                done.result(FINISH_WAIT)
            except Exception:  # already logged by the writer; closing goes on
                pass
        self.writer.close()
        self.hub.close()
        self.estop.close()
        self.bus.close()
        self.session.close()

    # --- starting a trial ------------------------------------------------------------------------------

    def _world(self, session: SessionOut) -> World:
        return find_world(session.world, self.worlds_dir)

    def _start(self, session: SessionOut, slot: Slot, actor: str, drive_back: bool = False) -> TrialOut:
        """``drive_back``: drive the robot back to the start first (the runner's own follow-up trials)."""
        world, ns, began = self._world(session), session.robot_namespace, time.monotonic()
        self.pauses.check(session)
        with self._cond:
            robot = self._robot(ns)
            if self._stopping.is_set():
                raise RunnerError("the service is stopping")
            robot.check_idle(self.config.pose_source)
            if not self.config.teleports and not robot.confirmed and not drive_back:
                self._check_at_start(robot, world, session)
            robot.starting = True
        try:
            if self.config.teleports:
                self._reset(robot, world, session, slot)
            elif drive_back:
                self._drive_back(robot, world, session)
            model_hash = self._select_model(robot, session, slot)
            with self._cond:
                start = robot.fresh_pose(self.config.pose_source, self.config.pose_timeout)
                if not self.config.teleports and not robot.confirmed:
                    self._check_at_start(robot, world, session)
                battery = self.batteries.voltage(ns)
            trial = self.store.create_trial(session.id, slot, Pose(x=start.x, y=start.y, yaw=start.yaw),
                                            model_hash=model_hash, battery_start=battery, actor=actor)
            with self._cond:
                stopped = self.pauses.stopped_during(ns, began)
                if not stopped:
                    self._begin(robot, trial, world)
            if stopped:  # an emergency stop came while this start was being prepared: no goal goes out
                self.store.finish_trial(trial.id, Outcome.aborted, actor=actor, battery_end=battery,
                                        reason=EMERGENCY_STOP.reason, note="emergency stop while the trial started")
                raise RunnerError(f"robot '{robot.name}' was emergency-stopped while the trial started")
            return trial
        finally:
            with self._cond:
                robot.starting = False

    def _begin(self, robot: RobotState, trial: TrialOut, world: World) -> None:
        """Start the clock at the latest pose and send the goal (under the lock)."""
        start = robot.poses[self.config.pose_source]
        watch = TrialWatch(trial, robot.ns, world, self.config.rules, start.t, (start.x, start.y), self.config.sim,
                           trust=self.config.trust, decisive=self.config.pose_source,
                           references=self._references(robot))
        robot.watch, robot.confirmed = watch, False
        self.writer.sample(trial.id, Sample(start.t, start.x, start.y, start.yaw, self.config.pose_source))
        goal = self.bus.publish_goal(robot.ns, trial.goal.x, trial.goal.y, start.t)
        self.writer.message(trial.id, Message(start.t, "goal_pose", codecs.POSE_STAMPED, goal))
        status = watch.status()
        self.hub.trial(robot.ns, status)
        self.bus.publish_trial_event({"type": "trial_started", "ns": robot.ns, **status})
        problem = robot.not_ready(self.config.pose_source)  # the agent or tracker may have gone meanwhile
        if problem:
            self._interrupt(robot, AGENT_GONE if not robot.agent_alive else TRACKING_LOST, problem)

    def _select_model(self, robot: RobotState, session: SessionOut, slot: Slot) -> str | None:
        """Have the agent switch to the slot's model (a session of one model: the session's, if the agent
        holds several) and check its answer; returns the hash it reported (None: nothing to select)."""
        model = session.plan.model_for(slot)
        if model is None:
            with self._cond:
                if len(robot.agent_models) < 2:
                    return None  # one model on both sides: it drives, as it always did
            model = session
        try:
            answer = self.bus.select_model(robot.ns, model.model_id, self.config.select_timeout)
        except SelectError as exc:
            raise RunnerError(str(exc)) from None
        reported = answer.get("hash") if isinstance(answer.get("hash"), str) else ""
        if model.model_hash and reported != model.model_hash:
            raise RunnerError(f"the agent's model {model.model_id!r} has hash {reported or '(none)'}, the session "
                              f"names {model.model_hash}: is it the same file?")
        return reported

    def _check_at_start(self, robot: RobotState, world: World, session: SessionOut) -> None:
        """Without a teleport a trial starts where an operator confirmed the robot, or (driving back) where
        the decisive pose puts it within the start tolerances."""
        confirm = f"confirm that robot '{robot.name}' is back at the start (POST /api/sessions/{session.id}/confirm-start)"
        if not self.config.drives_back:
            raise RunnerError(confirm + " first")
        seen = robot.fresh_pose(self.config.pose_source, self.config.pose_timeout)
        problem = not_at_start(seen.x, seen.y, seen.yaw, world, self.config, f"the {self.config.pose_source} pose")
        if problem:
            raise RunnerError(f"robot '{robot.name}' is not at the start: {problem}; {confirm}")

    def _drive_back(self, robot: RobotState, world: World, session: SessionOut) -> None:
        """Have the robot drive itself back to the start and wait until the decisive pose puts it there;
        RunnerError (the operator is asked) when a guard stopped it (:mod:`evaluation.return_drive`)."""
        source, c = self.config.pose_source, self.config
        with self._cond:
            seen = robot.fresh_pose(source, c.pose_timeout)
            if not_at_start(seen.x, seen.y, seen.yaw, world, c, "") is None:
                return
            trip, why = None, f"the virtual robot stopped on {robot.halted} and stays until reset"
            try:
                if not robot.halted:
                    trip = robot.trip = ReturnTrip(world, c, (seen.x, seen.y, seen.yaw, seen.t))
            except NoRoute as exc:
                why = str(exc)
            if trip is not None:
                self.bus.send_return(robot.ns, trip.request())
                self.hub.returning(robot.ns, trip.status())
                if not self._cond.wait_for(lambda: trip.finished or self._stopping.is_set(),
                                           c.return_timeout + c.pause_limit + 10.0) or not trip.finished:
                    trip.stop("the service stopped" if self._stopping.is_set() else "no answer in time")
                robot.trip, why = None, trip.why
                self.bus.send_stop(robot.ns)  # arrived or not: hold
                self.hub.returning(robot.ns, trip.status())
        if trip is not None and trip.state == "arrived":
            self.store.add_event("robot_returned", "runner", session_id=session.id, detail=trip.record())
            return
        self.store.add_event("return_stopped", "runner", session_id=session.id,
                             detail=trip.record() if trip is not None else {"why": why})
        raise RunnerError(f"robot '{robot.name}' did not drive back to the start: {why}; place it there and confirm "
                          f"(POST /api/sessions/{session.id}/confirm-start), then start the next trial")

    def _references(self, robot: RobotState) -> dict[str, Accepted]:
        """Where each source saw the robot as the trial begins: the decisive pose, and the other source's if
        it is fresh and (in simulation) stamped after the reset; the first poses of the trial start from there."""
        out = {}
        for source, seen in robot.poses.items():
            fresh = time.monotonic() - seen.received <= self.config.pose_timeout
            after_reset = robot.reset_t is None or seen.t >= robot.reset_t
            if source == self.config.pose_source or (fresh and after_reset):
                out[source] = Accepted(seen.x, seen.y, seen.yaw, seen.t, seen.received)
        return out

    def _reset(self, robot: RobotState, world: World, session: SessionOut, slot: Slot) -> None:
        """Put the virtual robot at its spawn with the seeded jitter and wait for a pose there."""
        target = jittered_spawn(world, self.config.jitter, [self.config.seed, session.id, slot.goal_index,
                                                            slot.repetition])
        with self._cond:
            robot.reset_t = None
        try:
            self.bus.reset(robot.ns, target, self.config.reset_timeout)
        except ResetError as exc:
            raise RunnerError(str(exc)) from None
        source, tol = self.config.pose_source, self.config.reset_tolerance
        with self._cond:
            if not self._cond.wait_for(lambda: robot.settled_at(source, target, tol), self.config.reset_timeout):
                raise RunnerError(f"robot '{robot.name}' was reset to ({target[0]:.3f}, {target[1]:.3f}) but no "
                                  f"reset event on {keys.sim_event(robot.ns)} and {source} pose within {tol} m "
                                  f"stamped after it came in {self.config.reset_timeout} s")
        self.store.add_event("robot_reset", "runner", session_id=session.id,
                             detail={"pose": list(target), "goal_index": slot.goal_index, "repetition": slot.repetition})


def create_runner(store: Store, zenoh_options: ZenohOptions, settings, config: RunnerConfig | None = None) -> Runner:
    """The runner ``arena serve`` attaches to its app, on a Zenoh session of its own."""
    return Runner(store, open_session(zenoh_options), config, worlds_dir=settings.worlds_dir)
