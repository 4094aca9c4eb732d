"""Collision judging checked on simulated crashes: simulated trials replayed through the evaluation service's
own decision code (``evaluation.trial_watch.TrialWatch``, which the runner uses for every trial).

Trials: the batched simulator (``sim.vec_env.BatchedNavEnv``, realistic LDS-01 and actuation, evaluation
goals, starts jittered by +-0.25 m and +-30 deg as ``arena evaluate`` does) in stage1-4 and generated
held-out worlds, driven by the shipped models ``ddqn_stage1`` (which crashes in most arenas but stage1) and
``ddqn_stage2`` (which mostly arrives), every other trial each, with epsilon-greedy exploration (0.3), so that
both crashes and arrivals are plentiful.
Per step it records the true pose, the commanded twist and the simulator's outcome (collision:
the centre's clearance under 0.12 m, ``domain.task.judge``, or out of bounds; the episode stops there).

Replay, as the service would receive the trial from a virtual robot and the tracker:

* ``tracked_pose`` at 30 Hz: the true path (linear between the 0.2 s steps) plus Gaussian noise of
  ``--noise`` (2 mm) per axis;
* ``scan`` at 5 Hz: a full 360-beam realistic LDS-01 scan of the true pose (0.0 under 0.12 m and for no
  return), through the wire codec;
* ``cmd_vel`` after each scan: the policy's command (0.15 m/s and its angular velocity), through the codec;
* after a simulated collision the robot stands where it hit (the virtual robot freezes on contact) while the
  agent keeps sending its last command, for up to 3 s; after a success or a timeout it stands and the agent
  sends zeros.

Counted: simulated collisions judged collision (must be all) and simulated successes judged collision (must
be none), per reason; how long after the simulated contact the service decided; what the scan rule alone
would have caught.

    .venv/bin/python bench/collisions.py [--trials-per-world 32] [--epsilon 0.3] [--seed 0] [--noise 0.002]
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
    os.environ.setdefault(_var, "1")  # one thread: the machine is shared

import argparse  # noqa: E402
import math  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from collections import Counter  # noqa: E402
from dataclasses import dataclass, field  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from domain.task import Outcome, TaskConfig  # noqa: E402
from domain.world import World, load_world  # noqa: E402
from evaluation.outcomes import Ending, TrialRules, judge_scan  # noqa: E402
from evaluation.schemas import Point, Pose, TrialOut  # noqa: E402
from evaluation.store import now  # noqa: E402
from evaluation.trial_watch import TrialWatch  # noqa: E402
from sim.kinematics import Realism  # noqa: E402
from sim.lidar import LidarModel, scan  # noqa: E402
from wire import codecs  # noqa: E402

MODELS = "ddqn_stage1,ddqn_stage2"  # copy i drives with model i % 2: one that crashes often, one that mostly arrives
JITTER = (0.25, math.radians(30))  # m, rad: as `arena evaluate`
POSE_HZ = 30.0  # the tracker's frame rate
TAIL_S = 3.0  # s the replay goes on after the simulated trial ended, if the service has not decided yet
T0 = 1.7e9  # stamp of the goal (a plausible epoch time, as on the wire)
REASONS = ["footprint", "stall", "out_of_bounds", "scan_range", "goal_reached", "timeout", "undecided"]


@dataclass
class SimTrial:
    world: World
    goal: tuple[float, float]
    poses: np.ndarray  # (K + 1, 3) true x, y, yaw: the start, then where each step left the robot
    commands: np.ndarray  # (K, 2) the (v, w) commanded for each step
    outcome: str  # the simulator's: success | collision | timeout


@dataclass
class Judged:
    sim: SimTrial
    ending: Ending | None
    delay: float  # s from the simulated trial's end (its last step) to the service's decision
    scan_rule_alone: bool  # some scan of the trial would have ended it by the scan rule
    min_clearance: float  # m, of the true path (centre to the nearest obstacle surface)

    @property
    def reason(self) -> str:
        return self.ending.reason if self.ending is not None else "undecided"

    @property
    def collision(self) -> bool:
        return self.ending is not None and self.ending.outcome == Outcome.collision


def default_worlds(held_out: int = 4) -> list[World]:
    from sim.procgen import held_out_world

    return [load_world(f"stage{i}") for i in range(1, 5)] + [held_out_world(i) for i in range(held_out)]


def greedy_policy(names: str = MODELS):
    """Greedy actions for observations (N, 26), copy i by the i-th (cyclically) of the comma-separated shipped
    models ``names``; ``None`` for "random" (uniformly random actions)."""
    if names == "random":
        return None
    import torch

    from agent.model_file import load_model

    torch.set_num_threads(1)
    networks = [load_model(name).network for name in names.split(",")]

    def act(obs: np.ndarray) -> np.ndarray:
        with torch.inference_mode():
            greedy = np.stack([net(torch.from_numpy(obs)).argmax(dim=1).numpy() for net in networks])
        return greedy[np.arange(len(obs)) % len(networks), np.arange(len(obs))]

    return act


def simulate(world: World, trials: int, policy, epsilon: float, seed: int, task: TaskConfig) -> list[SimTrial]:
    """One episode in each of ``trials`` copies of a batched env; the first episode of each is kept."""
    from sim.vec_env import BatchedNavEnv

    env = BatchedNavEnv(world, n_envs=trials, task=task, seed=seed, eval_mode=True, jitter=JITTER,
                        lidar=LidarModel.realistic(), realism=Realism.realistic())
    obs = env.reset()
    goals = env.goals
    rng = np.random.default_rng(seed)
    poses = [[p] for p in env.poses]
    commands: list[list[tuple[float, float]]] = [[] for _ in range(trials)]
    outcome = np.zeros(trials, dtype=np.int8)
    angular = np.asarray(task.actions)
    while not outcome.all():
        greedy = policy(obs) if policy is not None else rng.integers(0, task.n_actions, trials)
        explore = rng.random(trials) < epsilon
        actions = np.where(explore, rng.integers(0, task.n_actions, trials), greedy)
        obs, _, _, _, info = env.step(actions)
        for i in np.flatnonzero(outcome == 0):
            poses[i].append(info["pose"][i])
            commands[i].append((task.linear_speed, float(angular[actions[i]])))
            outcome[i] = info["outcome"][i]
    return [SimTrial(world, (float(goals[i][0]), float(goals[i][1])), np.asarray(poses[i]), np.asarray(commands[i]),
                     Outcome.of_code(outcome[i])) for i in range(trials)]


def _record(trial: SimTrial) -> TrialOut:
    start = trial.poses[0]
    return TrialOut(id=1, session_id=1, world=trial.world.name, algorithm="ddqn", goal_index=0,
                    goal=Point(x=trial.goal[0], y=trial.goal[1]), repetition=0,
                    start=Pose(x=float(start[0]), y=float(start[1]), yaw=float(start[2])), started_at=now(),
                    ended_at=None, outcome=None, auto_outcome=None, override_reason=None, episode_time=None,
                    path_length=None, min_clearance=None, n_commands=None, shortest_path=None)


def replay(trial: SimTrial, rules: TrialRules, noise: float, rng: np.random.Generator, dt: float) -> Judged:
    """Feed the trial to a :class:`TrialWatch` as the runner would (scan, then the agent's command, then the
    tracker's poses until the next scan) until it decides."""
    lidar = LidarModel.realistic()
    steps = len(trial.commands)
    sub = round(dt * POSE_HZ)
    tail = round(TAIL_S / dt)
    crashed = trial.outcome == "collision"
    # the stream after the simulated end: the robot stands at its last pose
    frozen_cmd = trial.commands[-1] if crashed else np.zeros(2)
    poses = np.concatenate([trial.poses, np.repeat(trial.poses[-1:], tail, axis=0)])
    commands = np.concatenate([trial.commands, np.repeat(frozen_cmd[None], tail, axis=0)])
    velocity = np.concatenate([np.zeros((1, 2)), trial.commands, np.zeros((tail, 2))])[: len(poses)]
    scans = scan(trial.world, poses, rng, lidar, velocity=velocity)
    watch = TrialWatch(_record(trial), "bench", trial.world, rules, T0, tuple(trial.poses[0, :2]), sim=True)
    ending = watch.on_pose(*(poses[0, :2] + rng.normal(0, noise, 2)), T0)
    k = 0
    while ending is None and k < len(commands):
        t = T0 + dt * k
        wire_scan = codecs.decode_scan(codecs.encode_scan(scans[k], t, range_min=lidar.range_min,
                                                          range_max=lidar.range_max, scan_time=dt))
        ending = watch.on_scan(wire_scan.ranges, wire_scan.t, wire_scan.range_min, wire_scan.range_max)
        if ending is not None:
            break
        watch.on_command(*codecs.decode_twist(codecs.encode_twist(*commands[k])))
        for j in range(1, sub + 1):
            xy = poses[k, :2] + (poses[k + 1, :2] - poses[k, :2]) * (j / sub)
            ending = watch.on_pose(*(xy + rng.normal(0, noise, 2)), T0 + dt * (k * sub + j) / sub)
            if ending is not None:
                break
        k += 1
    scan_alone = any(judge_scan(rules, s, lidar.range_min, lidar.range_max) for s in scans)  # the whole stream
    clearance = float(trial.world.obstacles.clearance(trial.poses[:, :2]).min())
    return Judged(trial, ending, watch.last_t - (T0 + dt * steps), scan_alone, clearance)


@dataclass
class Summary:
    judged: list[Judged] = field(default_factory=list)

    def of(self, outcome: str) -> list[Judged]:
        return [j for j in self.judged if j.sim.outcome == outcome]

    @property
    def missed_collisions(self) -> list[Judged]:
        return [j for j in self.of("collision") if not j.collision]

    @property
    def false_collisions(self) -> list[Judged]:
        return [j for j in self.of("success") if j.collision]

    @property
    def ok(self) -> bool:
        return not self.missed_collisions and not self.false_collisions


def run(worlds: list[World], trials_per_world: int, epsilon: float, seed: int, noise: float,
        model: str = MODELS, rules: TrialRules | None = None) -> Summary:
    rules = rules or TrialRules()
    task = TaskConfig.paper()
    policy = greedy_policy(model)
    rng = np.random.default_rng([seed, 1])
    summary = Summary()
    for w, world in enumerate(worlds):
        for trial in simulate(world, trials_per_world, policy, epsilon, seed + 1000 * w, task):
            summary.judged.append(replay(trial, rules, noise, rng, task.dt))
    return summary


def _fmt_s(values: list[float]) -> str:
    if not values:
        return "-"
    return f"{statistics.median(values):+.2f} / {min(values):+.2f} / {max(values):+.2f}"


def report(summary: Summary, worlds: list[World], args: argparse.Namespace, wall_s: float) -> str:
    rows = []
    for outcome in ("collision", "success", "timeout"):
        mine = summary.of(outcome)
        reasons = Counter(j.reason for j in mine)
        rows.append([f"{outcome}", len(mine), sum(j.collision for j in mine)] + [reasons.get(r, 0) for r in REASONS])
    crashes = summary.of("collision")
    delays = {r: [j.delay for j in crashes if j.reason == r] for r in ("footprint", "stall")}
    scan_caught = sum(j.scan_rule_alone for j in crashes)
    clean = summary.of("success") + summary.of("timeout")
    closest = min((j.min_clearance for j in clean), default=math.inf)
    per_world = Counter((j.sim.world.name, j.sim.outcome) for j in summary.judged)
    world_rows = [[w.name] + [per_world.get((w.name, o), 0) for o in ("success", "collision", "timeout")]
                  for w in worlds]
    verdict = ("every simulated collision was judged a collision and no simulated success was"
               if summary.ok else
               f"FAILED: {len(summary.missed_collisions)} simulated collisions not judged collision, "
               f"{len(summary.false_collisions)} simulated successes judged collision")
    rules = TrialRules()
    command = (f".venv/bin/python bench/collisions.py --trials-per-world {args.trials_per_world} --epsilon "
               f"{args.epsilon} --seed {args.seed} --noise {args.noise} --held-out {args.held_out}"
               + (f" --model {args.model}" if args.model != MODELS else ""))
    return "\n\n".join([
        "## Collision judging on simulated crashes (`evaluation/outcomes.py`, `evaluation/trial_watch.py`)",
        f"{len(summary.judged)} simulated trials ({len(worlds)} worlds x {args.trials_per_world}: stage1-4 and "
        f"{args.held_out} generated held-out worlds; realistic LDS-01 and actuation; starts jittered +-0.25 m, "
        f"+-30 deg) driven by {' and '.join(f'`{m}`' for m in args.model.split(','))} (every other trial each) "
        f"with epsilon {args.epsilon}, each replayed through the runner's "
        f"`TrialWatch`: tracked pose at 30 Hz = truth + N(0, {args.noise * 1000:g} mm) per axis, 360-beam LDS-01 "
        "scans at 5 Hz (0.0 under 0.12 m) and cmd_vel through the wire codecs; after a simulated collision the "
        "pose freezes while the last command keeps coming (as the virtual robot). Rules at their defaults: "
        f"footprint {rules.footprint_radius} m + margin {rules.footprint_margin} m on the world file, stall = "
        f"linear.x > {rules.stall_speed} m/s for {rules.stall_time} s while moving < {rules.stall_distance} m, "
        f"scan = a valid return (within the scan's range_min/range_max) < {rules.collision_range} m.",
        f"Result: {verdict} ({len(summary.missed_collisions)} missed, {len(summary.false_collisions)} false).",
        "Service's decision per simulated outcome:",
        "| simulated | trials | judged collision | " + " | ".join(REASONS) + " |\n|" + "---|" * (3 + len(REASONS))
        + "\n" + "\n".join("| " + " | ".join(str(c) for c in row) + " |" for row in rows),
        "Decision time after the simulated collision step (s; median / min / max; negative: decided on a 30 Hz "
        f"pose before it): footprint {_fmt_s(delays['footprint'])}, stall {_fmt_s(delays['stall'])}. The scan "
        f"rule alone would have caught {scan_caught} of {len(crashes)} collisions (the LDS-01 reads 0.0 under "
        f"0.12 m). Closest approach of a trial that did not crash: {closest:.3f} m centre clearance "
        f"({closest - rules.footprint_radius - rules.footprint_margin:+.3f} m from the footprint threshold).",
        "Simulated outcomes per world:",
        "| world | success | collision | timeout |\n|---|---|---|---|\n"
        + "\n".join("| " + " | ".join(str(c) for c in row) + " |" for row in world_rows),
        f"Run time {wall_s:.0f} s. Command: `{command}`",
    ])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials-per-world", type=int, default=32)
    parser.add_argument("--epsilon", type=float, default=0.3)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--noise", type=float, default=0.002, help="m, tracked-pose noise per axis")
    parser.add_argument("--held-out", type=int, default=4, help="generated held-out worlds besides stage1-4")
    parser.add_argument("--model", default=MODELS,
                        help="shipped model names, comma-separated (trial i drives with the (i mod n)-th), or 'random'")
    parser.add_argument("--no-write", action="store_true", help="print only; leave BENCHMARKS.md alone")
    args = parser.parse_args()
    start = time.perf_counter()
    worlds = default_worlds(args.held_out)
    summary = run(worlds, args.trials_per_world, args.epsilon, args.seed, args.noise, args.model)
    body = report(summary, worlds, args, time.perf_counter() - start)
    print(body)
    if not args.no_write:
        from bench.report import write_section

        write_section("collisions", body)
    sys.exit(0 if summary.ok else 1)


if __name__ == "__main__":
    main()
