"""Simulator speed on one core, side by side with IR-SIM: agent steps/s and full 360-beam scans/s.

Agent step = one control step of every copy: motion, the 24-beam observation with noise, rewards,
termination and auto-reset (arena), or motion, lidar and the same 26-float observation built from the
robot's scan (IR-SIM 2.7.5, headless, N non-interacting robots in one world). Full scan = 360 noisy
beams from one pose. World: stage2 (3.7 m square with four cylinders), rebuilt as an IR-SIM world with
the same walls and cylinders and a diff-drive robot of radius 0.105 m. Rates are per CPU second, medians
of several repeats; ratios are against IR-SIM measured in the same run. Targets: >= 200,000 agent
steps/s at N = 256 and >= 50x IR-SIM per agent step.

    .venv/bin/python bench/sim.py [--repeats 5] [--sizes 1 64 256] [--seconds 1.0]
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
    os.environ[_var] = "1"  # single thread, before numpy loads

import argparse  # noqa: E402
import math  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
import yaml  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from bench.report import table, write_section  # noqa: E402
from domain.scan import OBSERVED_BEAMS  # noqa: E402
from domain.task import TaskConfig  # noqa: E402
from domain.world import World, load_world  # noqa: E402
from sim.kinematics import ROBOT_RADIUS  # noqa: E402
from sim.lidar import LDS01, scan  # noqa: E402
from sim.vec_env import BatchedNavEnv  # noqa: E402

TARGET_STEPS = 200_000
TARGET_RATIO = 50.0
IRSIM_REPEATS = 3  # an IR-SIM step of 256 robots with 360-beam lidars takes seconds
ACTIONS = np.array(TaskConfig.paper().actions)


def rate(run, units: int, seconds: float, repeats: int) -> float:
    """Median units per CPU second of ``run(k)`` (k iterations of ``units`` each), k sized so a repeat
    takes about ``seconds``. CPU time (single thread) rather than wall time, as the machine is shared;
    the sizing runs double as warm-up, and one that already took ``seconds`` counts as a repeat."""
    k, rates = 1, []
    while True:
        start = time.process_time()
        run(k)
        took = max(time.process_time() - start, 1e-9)
        if took >= seconds / 20:
            break
        k *= 2
    if took >= seconds:
        rates.append(k * units / took)
    k = max(1, round(k * seconds / took))
    while len(rates) < repeats:
        start = time.process_time()
        run(k)
        rates.append(k * units / max(time.process_time() - start, 1e-9))
    return statistics.median(rates)


# ----- arena


def arena_steps(world: World, n: int, seconds: float, repeats: int) -> float:
    env = BatchedNavEnv(world, n_envs=n, seed=0)
    env.reset()
    actions = np.random.default_rng(0).integers(0, len(ACTIONS), (4096, n))

    def run(k: int) -> None:
        for i in range(k):
            env.step(actions[i % len(actions)])

    return rate(run, n, seconds, repeats)


def free_poses(world: World, n: int, rng: np.random.Generator) -> np.ndarray:
    b, poses = world.bounds, []
    while len(poses) < n:
        x, y = rng.uniform(b.xmin, b.xmax), rng.uniform(b.ymin, b.ymax)
        if world.clearance(x, y) > ROBOT_RADIUS:
            poses.append((x, y, rng.uniform(-math.pi, math.pi)))
    return np.array(poses)


def arena_scans(world: World, n: int, seconds: float, repeats: int) -> float:
    rng = np.random.default_rng(0)
    poses = free_poses(world, n, rng)

    def run(k: int) -> None:
        for _ in range(k):
            scan(world, poses, rng)

    return rate(run, n, seconds, repeats)


# ----- IR-SIM


def irsim_world(world: World, n: int, beams: int, path: Path) -> Path:
    """``world`` as an IR-SIM YAML file with ``n`` unobstructed diff-drive robots at the spawn."""
    b, margin = world.bounds, 0.3
    s = world.spawn
    lidar = {"name": "lidar2d", "range_min": LDS01.range_min, "range_max": LDS01.range_max, "number": beams,
             "angle_range": 2 * math.pi, "noise": True, "std": LDS01.noise_sigma, "angle_std": 0.0}
    config = {
        "world": {"width": b.xmax - b.xmin + 2 * margin, "height": b.ymax - b.ymin + 2 * margin,
                  "offset": [b.xmin - margin, b.ymin - margin], "step_time": TaskConfig.paper().dt,
                  "collision_mode": "unobstructed"},
        "robot": [{"number": n, "distribution": {"name": "manual"}, "kinematics": {"name": "diff"},
                   "shape": {"name": "circle", "radius": ROBOT_RADIUS}, "state": [[s.x, s.y, s.yaw]] * n,
                   "vel_max": [0.22, 2.84], "vel_min": [-0.22, -2.84], "unobstructed": True, "sensors": [lidar]}],
        "obstacle": [{"shape": {"name": "rectangle", "length": w.size[0], "width": w.size[1]},
                      "state": [*w.center, math.radians(w.yaw_deg)]} for w in world.walls]
        + [{"shape": {"name": "circle", "radius": c.radius}, "state": [*c.center, 0.0]} for c in world.cylinders],
    }
    path.write_text(yaml.safe_dump(config))
    return path


def irsim_rate(world: World, n: int, beams: int, seconds: float, repeats: int, observe: bool) -> float:
    """IR-SIM robot-steps/s with ``beams``-beam lidars; ``observe`` also builds each robot's observation."""
    import irsim

    with tempfile.TemporaryDirectory() as tmp:
        env = irsim.make(str(irsim_world(world, n, beams, Path(tmp) / "world.yaml")), display=False,
                         disable_all_plot=True, log_level="ERROR", seed=0)
    rng = np.random.default_rng(0)
    goal = np.array(world.evaluation_goals[0])
    picks = np.linspace(0, beams, len(OBSERVED_BEAMS), endpoint=False).astype(int)

    def run(k: int) -> None:
        for _ in range(k):
            w = ACTIONS[rng.integers(0, len(ACTIONS), n)]
            env.step([np.array([[0.15], [wi]]) for wi in w])
            if observe:
                for robot in env.robot_list:
                    x, y, yaw = robot.state[:3, 0]
                    ranges = np.minimum(robot.get_lidar_scan()["ranges"][picks], LDS01.range_max)
                    heading = (math.atan2(goal[1] - y, goal[0] - x) - yaw + math.pi) % (2 * math.pi) - math.pi
                    np.r_[ranges, heading, math.hypot(*(goal - (x, y)))].astype(np.float32)

    return rate(run, n, seconds, repeats)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--sizes", type=int, nargs="+", default=[1, 64, 256])
    parser.add_argument("--seconds", type=float, default=1.0, help="target duration of one repeat")
    args = parser.parse_args()
    world = load_world("stage2")
    rows, results = [], {}
    for n in args.sizes:
        ours_step = arena_steps(world, n, args.seconds, args.repeats)
        theirs_step = irsim_rate(world, n, len(OBSERVED_BEAMS), args.seconds, IRSIM_REPEATS, observe=True)
        ours_scan = arena_scans(world, n, args.seconds, args.repeats)
        theirs_scan = irsim_rate(world, n, LDS01.n_beams, args.seconds, IRSIM_REPEATS, observe=False)
        results[n] = (ours_step, ours_step / theirs_step)
        rows.append([n, f"{ours_step:,.0f}", f"{theirs_step:,.0f}", f"{ours_step / theirs_step:,.0f}x",
                     f"{ours_scan:,.0f}", f"{theirs_scan:,.0f}", f"{ours_scan / theirs_scan:,.0f}x"])
        print(f"N={n}: agent steps/s arena {ours_step:,.0f} vs IR-SIM {theirs_step:,.0f} "
              f"({ours_step / theirs_step:,.0f}x); 360-beam scans/s {ours_scan:,.0f} vs {theirs_scan:,.0f} "
              f"({ours_scan / theirs_scan:,.0f}x)", flush=True)
    biggest = max(args.sizes)
    steps, ratio = results[biggest]
    verdict = (f"At N = {biggest}: {steps:,.0f} agent steps/s (target {TARGET_STEPS:,}: "
               f"{'met' if steps >= TARGET_STEPS else 'NOT met'}), {ratio:,.0f}x IR-SIM (target {TARGET_RATIO:.0f}x: "
               f"{'met' if ratio >= TARGET_RATIO else 'NOT met'}).")
    print(verdict)
    sizes = " ".join(str(n) for n in args.sizes)
    command = f".venv/bin/python bench/sim.py --repeats {args.repeats} --sizes {sizes} --seconds {args.seconds}"
    body = "\n\n".join([
        "## Simulator (`sim/vec_env.py`, `sim/lidar.py`) vs IR-SIM",
        "One core (OMP/MKL/OpenBLAS threads = 1), rates per CPU second of the benchmark process (the "
        f"machine is shared), world `stage2`, median of {args.repeats} repeats (IR-SIM: {IRSIM_REPEATS}) of "
        f"about {args.seconds} s. *Agent step*: one control step of one copy with the "
        "24-beam noisy observation (arena: plus rewards, termination and auto-reset under random actions; "
        "IR-SIM 2.7.5: headless `env.step` of N unobstructed diff-drive robots in one world, plus building "
        "each robot's 26-float observation from its scan). *Scan*: one full 360-beam noisy scan "
        "(arena: `sim.lidar.scan` of N poses at once; IR-SIM: robot-steps with a 360-beam lidar). "
        f"Targets: >= {TARGET_STEPS:,} agent steps/s at N = 256 and >= {TARGET_RATIO:.0f}x IR-SIM per agent step.",
        table(["N", "agent steps/s", "IR-SIM steps/s", "ratio", "scans/s", "IR-SIM scans/s", "ratio"], rows),
        verdict,
        f"Command: `{command}`",
    ])
    write_section("sim", body)


if __name__ == "__main__":
    main()
