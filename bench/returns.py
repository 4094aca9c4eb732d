"""Driving back to the start: how safe and how exact the return drive is, for both controllers.

Two measurements:

* ``--returns`` (default): returns simulated in-process from where real trials end. The shipped model drives
  the paper's protocol in stage1-4 (``agent.evaluate.run_trials``: realistic LDS-01 and actuation, jittered
  starts); each trial's last pose (its heading from the last step) is a return's start, as the service's
  runner would see it. From there the service's own code plans and watches the drive
  (:class:`evaluation.return_drive.ReturnTrip`: the route, the guards, arrival = within the start
  tolerances for 0.5 s) and the agent's own controller drives it (:class:`agent.return_drive.GoToPose`),
  on a Burger simulated at 30 Hz with the realistic actuation (firmware clamp, acceleration limit, motor
  noise), a 0.067 s command latency, and tracker poses 0.067 s old with 3 mm / 0.6 deg of noise.
  ``policy``: the model itself drives to the start as to a goal (``sim.vec_env.BatchedNavEnv``, the realistic
  models), then the controller does the rest. Collision: the true centre closer than the footprint (0.105 m)
  to an obstacle at any tick. A trial that ended in contact (true clearance under the footprint) is no
  return: the virtual robot stays frozen and the operator is asked.
* ``--session N``: a whole unattended session on the real processes (``arena serve --sim --no-teleport``,
  virtual robot with its camera, the tracker, the agent), N trials of one model; every trial's start is
  checked against the simulator's ground truth (``arena/NS/sim/truth``), every drive back for contact on the
  truth, and operator actions (the runner's chain stopping) are counted.

    .venv/bin/python bench/returns.py [--trials 8] [--model ddqn_general] [--controllers path,policy]
    .venv/bin/python bench/returns.py --session 16 --world stage1 --model ddqn_stage1
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
    os.environ.setdefault(_var, "1")  # one thread: the machine is shared

import argparse  # noqa: E402
import math  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import threading  # noqa: E402
import time  # noqa: E402
from collections import deque  # noqa: E402
from dataclasses import dataclass  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from agent.return_drive import GoToPose  # noqa: E402
from domain.robot import FOOTPRINT_RADIUS  # noqa: E402
from domain.world import World, load_world  # noqa: E402
from evaluation.return_drive import NoRoute, ReturnTrip, start_offset  # noqa: E402
from evaluation.runner_config import RunnerConfig  # noqa: E402
from sim.kinematics import Drive, Realism, integrate  # noqa: E402

DT = 1 / 30  # physics and tracker rate
LAG_TICKS = 2  # command latency and tracker age, in ticks (0.067 s each)
POSE_NOISE = (0.003, math.radians(0.6))  # m, rad per measured pose
WORLDS = ("stage1", "stage2", "stage3", "stage4")


@dataclass
class Return:
    world: str
    controller: str
    outcome: str  # arrived | stopped | collision | no route | contact (the trial ended touching: no return)
    time: float = math.nan  # s of robot time
    position_error: float = math.nan  # m, truth vs spawn at arrival
    heading_error: float = math.nan  # deg
    min_clearance: float = math.nan  # m, truth
    why: str = ""


class SimBurger:
    """A Burger at 30 Hz with the realistic actuation, a command latency and a lagging, noisy tracker."""

    def __init__(self, pose: tuple[float, float, float], rng: np.random.Generator) -> None:
        self.drive = Drive(1, Realism.realistic(), DT)
        self.truth = np.array([pose], dtype=float)
        self.rng = rng
        self.commands = deque([(0.0, 0.0)] * LAG_TICKS)
        self.seen = deque([self.truth[0].copy()] * (LAG_TICKS + 1), maxlen=LAG_TICKS + 1)

    def step(self, v: float, w: float) -> None:
        self.commands.append((v, w))
        cv, cw = self.commands.popleft()
        moving = cv or cw or np.any(self.drive.velocity)
        noise = self.rng.standard_normal((1, 2)) if moving else np.zeros((1, 2))
        av, aw = self.drive.apply(np.array([cv]), np.array([cw]), noise)
        self.truth = integrate(self.truth, av, aw, DT)
        self.seen.append(self.truth[0].copy())

    def measured(self) -> tuple[float, float, float]:
        x, y, yaw = self.seen[0]
        n = self.rng.standard_normal(3)
        return x + POSE_NOISE[0] * n[0], y + POSE_NOISE[0] * n[1], math.remainder(yaw + POSE_NOISE[1] * n[2], math.tau)


def drive_back(world: World, config: RunnerConfig, pose: tuple[float, float, float], t0: float,
               rng: np.random.Generator, controller: str, policy_time: float = 0.0) -> Return:
    """The controller's part of a return from ``pose`` (truth), watched by the service's ReturnTrip."""
    robot = SimBurger(pose, rng)
    try:
        trip = ReturnTrip(world, config, (*robot.measured(), t0))
    except NoRoute as exc:
        return Return(world.name, controller, "no route", why=str(exc))
    request = trip.request()
    go = GoToPose(tuple(tuple(p) for p in request["path"]), request["pose"][2], tuple(request["tolerance"]))
    t, clearance = t0, world.clearance(*pose[:2])
    while not trip.finished:
        t += DT
        seen = robot.measured()
        v, w = go.command(*seen)
        robot.step(v, w)
        trip.on_pose(*seen, t)
        clearance = min(clearance, world.clearance(*robot.truth[0, :2]))
        if clearance < FOOTPRINT_RADIUS:
            return Return(world.name, controller, "collision", t - t0 + policy_time, min_clearance=clearance)
    for _ in range(LAG_TICKS + 3):  # the stop reaches the wheels after the latency
        robot.step(0.0, 0.0)
    off, turn = start_offset(*robot.truth[0], world)
    return Return(world.name, controller, trip.state, t - t0 + policy_time, off, math.degrees(turn), clearance, trip.why)


def trial_ends(model, world: World, trials: int, seed: int) -> list[tuple[float, float, float]]:
    """Where the model's trials of the paper's protocol end (x, y and the heading of the last step)."""
    from agent.evaluate import run_trials
    from domain.task import task_config

    task = task_config(model.metadata.get("task", "paper"))
    ends = []
    for trial in run_trials(model, world, task, trials=trials, seed=seed, warn_other_world=False):
        (x0, y0), (x1, y1) = trial.path[-2] if len(trial.path) > 1 else trial.path[-1], trial.path[-1]
        yaw = math.atan2(y1 - y0, x1 - x0) if math.hypot(x1 - x0, y1 - y0) > 1e-6 else world.spawn.yaw
        ends.append((float(x1), float(y1), yaw))
    return ends


def policy_legs(model, world: World, starts: list[tuple[float, float, float]], seed: int):
    """The model driving from each start to the spawn as to a goal: (outcome, truth pose at the end, seconds,
    smallest true clearance) per start."""
    import torch

    from agent.evaluate import Conditions
    from agent.model_file import reduction_of
    from domain.task import task_config
    from sim.vec_env import BatchedNavEnv

    task = task_config(model.metadata.get("task", "paper"))
    lidar, realism = Conditions().models()
    env = BatchedNavEnv(world, n_envs=len(starts), task=task, seed=seed, lidar=lidar, realism=realism,
                        observation=reduction_of(model))
    spawn = (world.spawn.x, world.spawn.y)
    env.set_goals(np.tile(spawn, (len(starts), 1)))
    env.reset()
    obs = np.stack([env.reset_to(i, s, spawn) for i, s in enumerate(starts)])
    outcome = np.zeros(len(starts), dtype=np.int8)
    steps = np.zeros(len(starts), dtype=int)
    ends = np.array(starts, dtype=float)
    clear = np.array([world.clearance(*s[:2]) for s in starts])
    with torch.inference_mode():
        while not outcome.all():
            actions = model.network(torch.from_numpy(obs)).argmax(dim=1).numpy()
            obs, _, _, _, info = env.step(actions)
            running = np.flatnonzero(outcome == 0)
            ends[running] = info["pose"][running]
            clear[running] = np.minimum(clear[running], world.obstacles.clearance(info["pose"][running, :2]))
            steps[running] += 1
            outcome[running] = info["outcome"][running]
    return [(int(o), tuple(e), s * task.dt, c) for o, e, s, c in zip(outcome, ends, steps, clear)]


def simulate(args) -> list[Return]:
    from agent.model_file import load_model

    model = load_model(args.model)
    config = RunnerConfig(sim=True, teleport=False)
    rng = np.random.default_rng(args.seed)
    out: list[Return] = []
    for name in args.worlds.split(","):
        world = load_world(name)
        ends = trial_ends(model, world, args.trials, args.seed)
        free = [e for e in ends if world.clearance(*e[:2]) >= FOOTPRINT_RADIUS]
        touching = len(ends) - len(free)
        for controller in args.controllers.split(","):
            out += [Return(name, controller, "contact") for _ in range(touching)]
            if controller == "path":
                out += [drive_back(world, config, e, 0.0, rng, "path") for e in free]
                continue
            for code, end, seconds, clearance in policy_legs(model, world, free, args.seed):
                if code == 2 or clearance < FOOTPRINT_RADIUS:
                    out.append(Return(name, "policy", "collision", seconds, min_clearance=clearance))
                elif code == 3:
                    out.append(Return(name, "policy", "stopped", seconds, why="the policy timed out"))
                else:
                    leg = drive_back(world, config, end, 0.0, rng, "policy", policy_time=seconds)
                    leg.min_clearance = min(leg.min_clearance, clearance)
                    out.append(leg)
        print(f"  {name}: {len(ends)} trial ends, {touching} in contact", flush=True)
    return out


def _stats(values: list[float], fmt: str) -> str:
    v = np.asarray([x for x in values if math.isfinite(x)])
    if not v.size:
        return "–"
    return f"{fmt.format(np.median(v))} / {fmt.format(np.percentile(v, 95))} / {fmt.format(v.max())}"


def summary(returns: list[Return], config: RunnerConfig) -> str:
    from bench.report import table

    rows = []
    for controller in sorted({r.controller for r in returns}):
        mine = [r for r in returns if r.controller == controller and r.outcome != "contact"]
        done = [r for r in mine if r.outcome == "arrived"]
        times = [r.time for r in done]
        within = sum(r.position_error <= config.start_position_tolerance
                     and r.heading_error <= math.degrees(config.start_heading_tolerance) for r in done)
        rows.append([controller, len(mine), sum(r.outcome == "collision" for r in mine), len(done),
                     sum(r.outcome in ("stopped", "no route") for r in mine),
                     f"{np.median(times):.1f} ({min(times):.1f}-{max(times):.1f})" if times else "–",
                     _stats([r.position_error * 1000 for r in done], "{:.0f}"),
                     _stats([r.heading_error for r in done], "{:.1f}"), f"{within}/{len(done)}",
                     f"{min((r.min_clearance for r in mine if math.isfinite(r.min_clearance)), default=math.nan):.3f}"])
    return table(["controller", "returns", "collisions", "arrived", "stopped (operator asked)",
                  "time per return, s: median (range)", "final position error vs truth, mm: median / p95 / max",
                  "final heading error vs truth, deg: median / p95 / max", "within tolerance (truth)",
                  "smallest true clearance, m"], rows)


# --- a whole session on the real processes ----------------------------------------------------------------


def _free_port() -> int:
    import socket

    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def session(args) -> str:
    """An unattended no-teleport session on the real processes; its figures as markdown."""
    from arena.demo import model_refs
    from arena.pipeline import Pipeline
    from bench.report import table
    from wire import codecs, keys
    from wire.session import open_session
    from wire.subscriber import decode_json, subscribe

    world, config, ns = load_world(args.world), RunnerConfig(sim=True, teleport=False), "tb3_1"
    lock = threading.Lock()
    seen = {"truth": None, "running": False}
    starts: list[tuple[float, float]] = []  # the truth's offset from the spawn as each trial starts: m, deg
    contacts: list[dict] = []  # the virtual robot's collision events while no trial ran (on a drive back)

    def on_truth(_k, odom) -> None:
        with lock:
            seen["truth"] = odom

    def on_trial(_k, event: dict) -> None:
        with lock:
            if event.get("type") == "trial_started" and seen["truth"] is not None:
                t = seen["truth"]
                off, turn = start_offset(t.x, t.y, t.yaw, world)
                starts.append((off, math.degrees(turn)))
            seen["running"] = event.get("type") == "trial_started"

    def on_sim(_k, event: dict) -> None:
        with lock:
            if event.get("type") == "collision" and not seen["running"]:
                contacts.append(event)

    watcher = open_session()
    subs = [subscribe(watcher, keys.sim_truth(ns), codecs.decode_odom, on_truth),
            subscribe(watcher, keys.trial_events(), decode_json, on_trial),
            subscribe(watcher, keys.sim_event(ns), decode_json, on_sim)]
    wall = time.perf_counter()
    per_goal = max(1, args.session // len(world.evaluation_goals))
    refs = model_refs(args.models) if args.models else ()
    if refs:  # one counterbalanced session of them all: ``per_goal`` trials per goal in all, shared out
        per_goal = max(1, per_goal // len(refs))
    try:
        with Pipeline(Path(tempfile.mkdtemp(prefix="arena-returns-")), port=_free_port(), speed=args.speed) as pipe:
            pipe.start_service(extra=["--no-teleport"])
            pipe.start_scene(args.world)
            pipe.start_agent(list(args.models) if refs else args.model)
            done = pipe.run_session(name="returns bench", world=args.world, algorithm=args.model.split("_")[0],
                                    model=args.model, trials_per_goal=per_goal, models=refs,
                                    progress=lambda d, n: print(f"  trials done: {d}/{n}", flush=True))
            deadline = time.monotonic() + 120  # the drive back after the last trial
            while time.monotonic() < deadline:
                events = pipe.api.get(f"/api/sessions/{done.id}/events")
                if sum(e["kind"] in ("robot_returned", "return_stopped") for e in events) >= done.trials_planned:
                    break
                time.sleep(1.0)
            trials = pipe.api.get(f"/api/sessions/{done.id}/trials")
    finally:
        for sub in subs:
            sub.undeclare()
        watcher.close()
    returned = [e["detail"] for e in events if e["kind"] == "robot_returned"]
    stopped = [e["detail"] for e in events if e["kind"] == "return_stopped"]
    operator = sum(e["kind"] == "autorun_stopped" for e in events)
    outcomes = {o: sum(t["outcome"] == o for t in trials) for o in sorted({t["outcome"] for t in trials})}
    times = [d["time"] for d in returned]
    within = sum(off <= config.start_position_tolerance and turn <= math.degrees(config.start_heading_tolerance)
                 for off, turn in starts)
    rows = [["trials", f"{len(trials)} ({', '.join(f'{k} {v}' for k, v in outcomes.items())})"],
            ["operator actions needed (the runner's chain stopped)", operator],
            ["drives back: arrived / stopped", f"{len(returned)} / {len(stopped)}"],
            ["collisions on a drive back (virtual robot's contact events)", len(contacts)],
            ["time per drive back, s: median (range)",
             f"{np.median(times):.1f} ({min(times):.1f}-{max(times):.1f})" if times else "–"],
            ["trial starts within the start tolerances (truth)", f"{within}/{len(starts)}"],
            ["start position error vs truth, mm: median / p95 / max", _stats([o * 1000 for o, _ in starts], "{:.0f}")],
            ["start heading error vs truth, deg: median / p95 / max", _stats([d for _, d in starts], "{:.1f}")],
            ["wall time, s", f"{time.perf_counter() - wall:.0f}"]]
    which = f"--models {' '.join(args.models)}" if refs else f"--model {args.model}"
    command = f"bench/returns.py --session {args.session} --world {args.world} {which} --speed {args.speed:g}"
    return table(["unattended no-teleport session", "figure"], rows) + f"\n\nCommand: `{command}`"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", default="ddqn_general", help="shipped model (default: ddqn_general)")
    parser.add_argument("--worlds", default=",".join(WORLDS), help="worlds of the simulated returns")
    parser.add_argument("--trials", type=int, default=8, help="trials per goal whose ends start returns (default 8)")
    parser.add_argument("--controllers", default="path,policy", help="path, policy or both (default)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--session", type=int, metavar="N", help="instead: an unattended N-trial session on the "
                                                                  "real processes (a multiple of the world's goals)")
    parser.add_argument("--world", default="stage1", help="with --session: the world (default stage1)")
    parser.add_argument("--speed", type=float, default=1.0, help="with --session: simulation speed")
    parser.add_argument("--models", nargs="+", metavar="MODEL", help="with --session: one counterbalanced (ABBA) "
                                                                     "session of these models instead of --model")
    args = parser.parse_args()
    start = time.perf_counter()
    config = RunnerConfig(sim=True, teleport=False)
    if args.session:
        print(session(args))
        return
    returns = simulate(args)
    print(summary(returns, config))
    touching = sum(r.outcome == "contact" for r in returns) // max(1, len(args.controllers.split(",")))
    print(f"\n{touching} trial(s) ended touching an obstacle (no return: the operator is asked).")
    for r in returns:
        if r.outcome in ("stopped", "no route", "collision"):
            print(f"- {r.controller} in {r.world}: {r.outcome} {r.why}".rstrip())
    print(f"\n{time.perf_counter() - start:.0f} s; `bench/returns.py --model {args.model} --trials {args.trials} "
          f"--controllers {args.controllers} --seed {args.seed}`")


if __name__ == "__main__":
    main()
