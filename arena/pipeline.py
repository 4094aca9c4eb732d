"""The whole system as separate processes: virtual robot + camera, tracker, live agent, evaluation service.

Used by ``arena demo`` and ``arena reproduce`` (and the end-to-end tests): each part is the same command a
user would start by hand, joined over embedded Zenoh (or a router with ``--connect``), so what runs here is
what runs in a lab, minus the robot's and the camera's physics.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from arena.processes import Child, ProcessGroup, arena_argv
from evaluation.client import ApiError, EvaluationClient
from evaluation.schemas import ModelRef, SessionCreate, SessionOut


@dataclass(frozen=True)
class RobotSpec:
    """One virtual robot of a fleet: its namespace, the id of its marker, and where it starts (None: the
    world's spawn)."""

    namespace: str
    marker_id: int
    spawn: tuple[float, float, float] | None = None


@dataclass
class Pipeline:
    """Starts and stops the parts; ``zenoh`` holds extra wire flags (e.g. ``--connect``) for every part."""

    data_dir: Path
    port: int = 8000
    speed: float = 1.0
    namespace: str = "tb3_1"
    marker_id: int = 0
    zenoh: list[str] = field(default_factory=list)
    echo: bool = False
    group: ProcessGroup = field(init=False)
    api: EvaluationClient = field(init=False)
    live: dict[str, Child] = field(default_factory=dict, init=False)  # parts that must stay up
    world: str | None = field(default=None, init=False)  # the scene's world, once started

    def __post_init__(self) -> None:
        self.data_dir.mkdir(parents=True, exist_ok=True)
        # One simulated clock for every simulator process (robots and camera), whenever each starts.
        self.group = ProcessGroup(echo=sys.stdout if self.echo else None, env={"ARENA_SIM_EPOCH": f"{time.time():.6f}"})
        self.api = EvaluationClient(f"http://127.0.0.1:{self.port}")

    def _start(self, name: str, *args: str, ready: str, timeout: float = 90.0) -> Child:
        child = self.group.start(name, arena_argv(*args, *self.zenoh))
        self.group.wait_for_line(child, ready, timeout)
        self.live[name] = child
        return child

    def stop(self, name: str) -> None:
        child = self.live.pop(name, None)
        if child is not None:
            self.group.stop(child)

    def start_router(self, port: int) -> Child:
        """A Zenoh router on ``tcp/127.0.0.1:PORT``; every part started after it joins it as a client
        (``zenoh`` becomes ``--connect`` to it). Start it again on the same port to replace a dead one."""
        endpoint = f"tcp/127.0.0.1:{port}"
        child = self.group.start("router", arena_argv("router", "--listen", endpoint))
        self.group.wait_for_line(child, "listening on", 30.0)
        self.live["router"] = child
        self.zenoh = ["--connect", endpoint]
        return child

    def start_service(self, pose: str = "tracker", extra: Sequence[str] = ()) -> None:
        """The evaluation service in simulation mode, following ``pose`` (tracker or odom) during trials;
        ``extra``: more ``arena serve`` options (e.g. ``--worlds-dir D``)."""
        self._start("serve", "serve", "--port", str(self.port), "--data-dir", str(self.data_dir), "--sim",
                    "--pose", pose, "--robot", self.namespace, *extra, ready="arena serve:")
        self.api.wait_up()
        self.api.token = (self.data_dir / "token").read_text().strip()

    def start_scene(self, world: str, resolution: str | None = None, ideal: bool = False) -> None:
        """The virtual robot with its camera in ``world`` (realistic LDS-01 and actuation unless ``ideal``),
        and the tracker on its frames.

        The camera is 1280 x 720 unless the arena spans 3.9 m or more (stage 3's 4 m arena): through the
        wide-angle lens the 0.12 m marker is then under 17 px in the far corners at 720p, too small for the
        detector, so such arenas get 1920 x 1080."""
        if resolution is None:
            from domain.world import load_world

            b = load_world(world).bounds
            resolution = "1920x1080" if max(b.xmax - b.xmin, b.ymax - b.ymin) >= 3.9 else "1280x720"
        self.stop("tracker")
        self.stop("robot")
        self.world = world  # the agents started next refuse goals outside its bounds
        camera = self.data_dir / f"camera-{Path(world).stem}.yaml"
        self._start("robot", "sim", "robot", "--world", world, "--namespace", self.namespace, "--camera",
                            "--marker-id", str(self.marker_id), "--speed", str(self.speed), "--resolution", resolution,
                            "--write-camera-info", str(camera), *(["--ideal"] if ideal else []), ready="ready")
        self._start("tracker", "tracker", "run", "--source", "zenoh", "--world", world, "--camera",
                              str(camera), "--robot", f"{self.marker_id}={self.namespace}", ready="ready")

    def start_fleet(self, world: str, robots: Sequence[RobotSpec]) -> None:
        """Several virtual robots in ``world`` (parts ``robot NS``), one overhead camera rendering them all
        from their ground truth (``camera``) and one tracker following every marker (``tracker``)."""
        self.world = world  # the agents started next refuse goals outside its bounds
        camera = self.data_dir / f"camera-{Path(world).stem}.yaml"
        for r in robots:
            spawn = () if r.spawn is None else ("--spawn=" + ",".join(f"{v:g}" for v in r.spawn),)
            self._start(f"robot {r.namespace}", "sim", "robot", "--world", world, "--namespace", r.namespace,
                        "--marker-id", str(r.marker_id), "--speed", str(self.speed), *spawn, ready="ready")
        whitelist = [arg for r in robots for arg in ("--robot", f"{r.marker_id}={r.namespace}")]
        self._start("camera", "sim", "camera", "--world", world, *whitelist, "--speed", str(self.speed),
                    "--write-camera-info", str(camera), ready="ready")
        self._start("tracker", "tracker", "run", "--source", "zenoh", "--world", world, "--camera", str(camera),
                    *whitelist, ready="ready")

    def start_foxglove(self, port: int, world: str | None = None) -> Child:
        """``arena foxglove`` on ``ws://127.0.0.1:PORT`` for the pipeline's robot, drawing ``world`` and then each
        trial's session's world, read from the pipeline's service."""
        return self._start("foxglove", "foxglove", "--port", str(port), "--namespace", self.namespace,
                           "--service", f"http://127.0.0.1:{self.port}", *(["--world", world] if world else []),
                           ready="ready")

    def start_agent(self, model: str | Sequence[str], pose: str = "tracker", namespace: str | None = None) -> Child:
        """The live agent of ``namespace`` (default: the pipeline's robot), holding ``model`` (or several);
        its part is ``agent`` for the pipeline's robot and ``agent NS`` for another."""
        ns = self.namespace if namespace is None else namespace
        name = "agent" if ns == self.namespace else f"agent {ns}"
        self.stop(name)
        world = ["--world", self.world] if self.world else []
        models = [model] if isinstance(model, str) else list(model)
        return self._start(name, "agent", "run", *(f for m in models for f in ("--model", m)), "--namespace", ns,
                           "--pose", pose, *world, ready="ready")

    def run_session(self, *, name: str, world: str, algorithm: str, model: str, trials_per_goal: int,
                    progress=None, timeout_per_trial: float = 150.0, stop=None,
                    models: Sequence[ModelRef] = (), order: str = "abba") -> SessionOut:
        """Create a session of the paper's protocol, run it unattended, return the finished session. With
        ``models`` (the agent holds them all) it is one counterbalanced session of them in ``order``, each
        model driving ``trials_per_goal`` trials per goal (``algorithm`` and ``model`` are then unused).

        ``stop`` (an object with ``requested``, e.g. :class:`wire.lifecycle.Shutdown`) ends the wait early
        with :class:`KeyboardInterrupt`, so Ctrl-C or SIGTERM during a session shuts everything down."""
        which = ({"models": list(models), "order": order, "trials_per_goal": trials_per_goal * len(models)} if models
                 else {"algorithm": algorithm, "model_id": model, "trials_per_goal": trials_per_goal})
        session = self.api.create_session(SessionCreate(
            name=name, world=world, robot_namespace=self.namespace, operator="arena demo", **which))
        self._start_first_trial(session.id)
        planned, done, idle_since, restarts = session.trials_planned, -1, None, 0
        deadline = time.monotonic() + planned * timeout_per_trial / max(self.speed, 1.0)
        while time.monotonic() < deadline:
            if stop is not None and stop.requested:
                raise KeyboardInterrupt
            session = self.api.session(session.id)
            if session.trials_done != done:
                done, restarts = session.trials_done, 0
                if progress:
                    progress(done, planned)
            running = self._running(session.id)
            if session.next_slot is None and not running:
                return session
            self.check_alive()
            running = running or self._returning()  # driving back to the start: the next trial follows
            # The service runs the plan trial after trial, but stops its chain when a trial cannot start
            # (e.g. right after an interrupted one, before a fresh pose): start the next one again, as an
            # operator would, a few times.
            idle_since = None if running else (idle_since or time.monotonic())
            if idle_since is not None and time.monotonic() - idle_since > 3.0:
                if restarts >= 5:
                    raise RuntimeError(f"session {name!r}: the next trial would not start (see the service's events)")
                try:
                    self.api.start_trial(session.id)
                except ApiError as exc:
                    print(f"    next trial not started yet: {exc}", flush=True)
                    if exc.status_code == 409 and "not at the start" in str(exc):
                        self._ask_return(session.id)  # (arena serve --no-teleport) as an operator would
                restarts, idle_since = restarts + 1, None
            time.sleep(0.5)
        raise TimeoutError(f"session {name!r} did not finish in time ({done}/{planned} trials)")

    def _start_first_trial(self, session_id: int, patience: float = 30.0) -> None:
        """Start the session's first trial, waiting while the service refuses because a part is still
        warming up (no fresh pose yet, the tracker not locked on, the agent not seen)."""
        deadline = time.monotonic() + patience
        while True:
            try:
                self.api.start_trial(session_id)
                return
            except ApiError as exc:
                if exc.status_code != 409 or time.monotonic() > deadline:
                    raise
                self.check_alive()
                time.sleep(1.0)

    def _running(self, session_id: int) -> bool:
        return any(t.outcome is None for t in self.api.session_trials(session_id))

    def _ask_return(self, session_id: int) -> None:
        try:
            self.api.post(f"/api/sessions/{session_id}/return", {"operator": "arena demo"})
        except ApiError as exc:
            print(f"    drive back not started: {exc}", flush=True)

    def _returning(self) -> bool:
        """The robot is driving itself back to the start (``arena serve --no-teleport``)."""
        state = self.api.get("/api/live/state").get("robots", {}).get(self.namespace, {})
        return (state.get("return") or {}).get("state") == "driving"

    def check_alive(self) -> None:
        """Raise with its last output if a part that must stay up has exited."""
        for child in self.live.values():
            if not child.alive:
                raise RuntimeError(f"{child.name} exited ({child.proc.returncode}):\n" + "\n".join(child.lines[-15:]))

    def stats(self, session_id: int) -> dict:
        """The session's statistics as ``/api/stats`` returns them."""
        return self.api.stats(session_id=session_id)

    def close(self) -> None:
        self.group.stop_all()
        self.api.close()

    def __enter__(self) -> Pipeline:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

