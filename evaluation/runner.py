"""The trial runner: sends a goal, follows the robot over Zenoh, ends the trial by the paper's rules.

Starting a trial publishes the goal to the robot's agent and starts the clock. Every pose (the decisive
source and the other one), scan, command and (thinned) overhead camera frame (:mod:`evaluation.camera`) that
follows is recorded for the trial; the first of
success, collision (footprint on the world's geometry, stall, scan or out of the arena) and timeout ends it
(:mod:`evaluation.outcomes`, applied by :class:`evaluation.trial_watch.TrialWatch`), and the agent is told to
stop. A trial is interrupted, not continued, when the tracker loses the robot, no pose came for
``pose_timeout``, or the agent's liveliness token disappears. With ``sim`` the runner resets the
virtual robot to its spawn (with seeded jitter) before each trial and starts the session's next planned
trial after each valid one, so a session runs unattended; otherwise an operator confirms the robot is back
at the start before each trial. Each robot namespace runs independently.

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
from evaluation.camera import CameraRecorder
from evaluation.live_hub import LiveHub
from evaluation.models import Outcome
from evaluation.namespaces import LruMap, TrackedNamespaces
from evaluation.outcomes import AGENT_GONE, NO_POSE, OPERATOR_ABORT, SERVICE_STOPPED, TRACKING_LOST, Ending
from evaluation.pose_trust import Accepted
from evaluation.robot_link import ResetError, RobotBus
from evaluation.robot_state import RobotState, Seen, jittered_spawn
from evaluation.runner_config import RunnerConfig
from evaluation.runner_protocol import RunnerError
from evaluation.schemas import COUNTED, Message, Pose, Sample, SessionOut, Slot, TrialOut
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
        with self._cond:
            self.hub.agent(ns, status=status)

    def on_tracker_status(self, ns: str, status: dict[str, Any]) -> None:
        with self._cond:
            robot = self._robot(ns)
            robot.tracker_state = status.get("state") if isinstance(status.get("state"), str) else None
            self.hub.tracker(ns, status)
            if robot.tracker_state == "lost" and robot.watch is not None and self.config.pose_source == "tracker":
                self._interrupt(robot, TRACKING_LOST, f"the tracker lost robot '{robot.name}'")

    def on_agent_alive(self, ns: str, alive: bool, announced: bool = True) -> None:
        """``announced``: the token came or went just now (or is the liveliness history at start-up); False:
        it was found by asking, on a robot followed only now, which no trial of this service has driven."""
        with self._cond:
            robot = self._robot(ns, ask_alive=False)
            robot.agent_alive = alive
            self.hub.agent(ns, alive=alive)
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
                self._robot(ns).reset_t = float(event["t"])
                self._cond.notify_all()

    def on_camera(self, raw: bytes, t: float) -> None:
        """A frame of the overhead camera: the live view's newest, and its share for each running trial
        (handed over outside the lock: the writer drops a frame that comes after its trial's end)."""
        self.hub.camera(raw, t)
        with self._cond:
            running = {r.watch.trial_id: r.watch.t0 for r in self._robots.values() if r.watch is not None}
        self.camera.offer(running, raw, t)

    def _watch_poses(self) -> None:
        """Interrupt trials whose robot has not been seen for ``pose_timeout`` (wall-clock seconds)."""
        source, limit = self.config.pose_source, self.config.pose_timeout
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
                for robot in [r for r in self._robots.values() if r.watch is not None]:
                    seen = robot.poses.get(source)
                    age = time.monotonic() - seen.received if seen else math.inf
                    if age > limit:
                        self._interrupt(robot, NO_POSE, f"no {source} pose of '{robot.name}' for "
                                        f"{age:.2f} s (limit {limit} s)")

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
        done = self.writer.finish(watch.trial_id, ending.outcome, actor=actor, metrics=watch.metrics(),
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
        if watch.sim and self.config.auto_continue and watch.ending.outcome in COUNTED:
            try:
                self._pool.submit(self._continue, watch.trial.session_id)
            except RuntimeError:  # the runner closed meanwhile
                pass

    def _continue(self, session_id: int) -> None:
        session = self.store.get_session(session_id)
        if session.next_slot is None:
            log.info("session %d has run its whole plan (%d trials)", session_id, session.trials_planned)
            return
        try:
            self._start(session, session.next_slot, "runner")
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
        if self.config.sim:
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
        self.bus.close()
        self.session.close()

    # --- starting a trial ------------------------------------------------------------------------------

    def _world(self, session: SessionOut) -> World:
        return find_world(session.world, self.worlds_dir)

    def _start(self, session: SessionOut, slot: Slot, actor: str) -> TrialOut:
        world, ns = self._world(session), session.robot_namespace
        with self._cond:
            robot = self._robot(ns)
            if self._stopping.is_set():
                raise RunnerError("the service is stopping")
            robot.check_idle(self.config.pose_source)
            if not self.config.sim and not robot.confirmed:
                raise RunnerError(f"confirm that robot '{robot.name}' is back at the start first "
                                  f"(POST /api/sessions/{session.id}/confirm-start)")
            robot.starting = True
        try:
            if self.config.sim:
                self._reset(robot, world, session, slot)
            with self._cond:
                start = robot.fresh_pose(self.config.pose_source, self.config.pose_timeout)
            trial = self.store.create_trial(session.id, slot, Pose(x=start.x, y=start.y, yaw=start.yaw), actor=actor)
            with self._cond:
                self._begin(robot, trial, world)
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
