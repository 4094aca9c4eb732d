"""Simulator speed on one core, side by side with IR-SIM and IR-SIM-X: agent steps/s and full 360-beam scans/s.

Agent step = one control step of one copy: motion, the 24-beam observation with noise, rewards, termination
and auto-reset (arena's ``BatchedNavEnv``, N copies in one batch, with its compiled step, and with its numpy
step for reference), or motion, lidar and the same 26-float observation built from the robot's scan (IR-SIM
2.7.5 and IR-SIM-X 1.1.4, IR-SIM's fork with C++ lidar, collision and kinematics; headless). Each peer runs
two ways: N independent single-robot environments (IR-SIM's best case: a world's cost per robot grows with
its robots; IR-SIM keeps its world in module globals, so each environment needs a process of its own, and N
of them do per CPU second what one does) and one world of N non-interacting robots; IR-SIM-X also in its
batch mode (a C++ SIMD world of N robots, shared obstacles, noise added in numpy). Full scan = 360 noisy
beams from one pose (arena: ``sim.lidar.scan`` of N poses at once; the peers: robot-steps of a single-robot
environment, or of IR-SIM-X's batch, with a 360-beam lidar). World: stage2 (3.7 m square with four
cylinders), rebuilt as an IR-SIM world with the same walls and cylinders and a diff-drive robot of radius
0.105 m. Rates are per CPU second of the process that does the work (the peers run as their own processes,
bench/irsim_peer.py), medians of several repeats; ratios are against peers measured in the same run.
IR-SIM-X installs the same ``irsim`` package as IR-SIM, so it runs from a virtual environment of its own,
made on first use under ``~/.cache/arena-bench`` (a few minutes: it compiles its C++ core).

Targets: >= 50x IR-SIM (independent environments) at N = 1, >= 500x at N = 256, ahead of IR-SIM-X (its
fastest way) at every N, all per agent step; >= 200,000 agent steps/s at N = 256.

    .venv/bin/python bench/sim.py [--repeats 5] [--sizes 1 64 256] [--seconds 1.0]
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
    os.environ[_var] = "1"  # single thread, before numpy loads (and in the peers' processes)

import argparse  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from bench.irsim_peer import rate  # noqa: E402
from bench.report import table, write_section  # noqa: E402
from domain.scan import OBSERVED_BEAMS  # noqa: E402
from domain.task import TaskConfig  # noqa: E402
from domain.world import World, load_world  # noqa: E402
from sim.kinematics import ROBOT_RADIUS  # noqa: E402
from sim.lidar import LDS01, scan  # noqa: E402
from sim.vec_env import BatchedNavEnv  # noqa: E402

TARGET_STEPS = 200_000  # agent steps/s at N = 256
TARGET_AT_1, TARGET_AT_256 = 50.0, 500.0  # x IR-SIM in independent environments
IRSIM_REPEATS = 3  # a peer's step of 256 robots takes about a second
IRSIMX = "irsim-x==1.1.4"
IRSIMX_VENV = Path.home() / ".cache" / "arena-bench" / "irsimx-1.1.4-venv"
PEER = Path(__file__).resolve().parent / "irsim_peer.py"
ACTIONS = np.array(TaskConfig.paper().actions)


# ----- arena


def arena_steps(world: World, n: int, seconds: float, repeats: int, compiled: bool = True) -> float:
    env = BatchedNavEnv(world, n_envs=n, seed=0, compiled=compiled)
    env.reset()
    actions = np.random.default_rng(0).integers(0, len(ACTIONS), (4096, n))
    env.step(actions[-1])  # loads (or compiles) the kernel outside the timing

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
    scan(world, poses, rng)  # loads the compiled ray caster outside the timing

    def run(k: int) -> None:
        for _ in range(k):
            scan(world, poses, rng)

    return rate(run, n, seconds, repeats)


# ----- IR-SIM and IR-SIM-X, each in a process of its own (bench/irsim_peer.py)


def irsim_config(world: World, n: int, beams: int) -> dict:
    """``world`` as an IR-SIM world (its YAML's content) with ``n`` unobstructed diff-drive robots at the spawn."""
    b, margin = world.bounds, 0.3
    s = world.spawn
    lidar = {"name": "lidar2d", "range_min": LDS01.range_min, "range_max": LDS01.range_max, "number": beams,
             "angle_range": 2 * math.pi, "noise": True, "std": LDS01.noise_sigma, "angle_std": 0.0}
    return {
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


def irsimx_python() -> Path:
    """The interpreter of IR-SIM-X's own virtual environment, made on first use: irsim-x installs the same
    ``irsim`` package as ir-sim, so the two cannot share the benchmark's environment."""
    python = IRSIMX_VENV / "bin" / "python"
    check = [str(python), "-c", "import irsim, yaml"]
    if python.exists() and subprocess.run(check, capture_output=True).returncode == 0:
        return python
    print(f"making {IRSIMX_VENV} with {IRSIMX} (it compiles its C++ core: minutes)", flush=True)
    subprocess.run([sys.executable, "-m", "venv", "--clear", str(IRSIMX_VENV)], check=True)
    subprocess.run([str(python), "-m", "pip", "install", "--quiet", IRSIMX, f"numpy=={np.__version__}", "pyyaml"],
                   check=True)
    subprocess.run(check, check=True)
    return python


def batch_config(world: World, beams: int) -> tuple[dict, list[dict]]:
    """``world`` for IR-SIM-X's batch mode: its YAML's content (one robot, repeated by the batch) and its
    obstacles as the batch world takes them."""
    b, margin = world.bounds, 0.3
    s = world.spawn
    config = {"world": {"width": b.xmax - b.xmin + 2 * margin, "height": b.ymax - b.ymin + 2 * margin,
                        "offset": [b.xmin - margin, b.ymin - margin], "step_time": TaskConfig.paper().dt},
              "robot": {"kinematics": {"name": "diff"}, "shape": {"name": "circle", "radius": ROBOT_RADIUS},
                        "state": [s.x, s.y, s.yaw], "vel_max": [0.22, 0.0, 2.84], "vel_min": [-0.22, 0.0, -2.84],
                        "sensors": [{"name": "lidar2d", "range_max": LDS01.range_max, "number": beams,
                                     "angle_range": 2 * math.pi}]}}
    if any(w.yaw_deg for w in world.walls):
        raise ValueError("the batch world's rectangles are axis-aligned")
    obstacles = ([{"type": "rect", "x": w.center[0], "y": w.center[1], "half_w": w.size[0] / 2,
                   "half_h": w.size[1] / 2} for w in world.walls]
                 + [{"type": "circle", "x": c.center[0], "y": c.center[1], "radius": c.radius} for c in world.cylinders])
    return config, obstacles


def peer(python: Path, world: World, robots: int, beams: int, seconds: float, batch: bool = False) -> dict:
    """A peer's robot-steps per CPU second of its own process, running one world of ``robots`` robots
    (1: one of N independent environments, which need a process each), or IR-SIM-X's batch of ``robots``
    (``batch``), with ``beams``-beam lidars, building each robot's observation when ``beams`` is the
    observation's."""
    observe = beams == len(OBSERVED_BEAMS)
    extra = {}
    if batch:
        config, obstacles = batch_config(world, beams)
        extra = {"batch": True, "robots": robots, "batch_obstacles": obstacles, "noise": LDS01.noise_sigma}
    spec = {**extra, "config": config if batch else irsim_config(world, robots, beams),
            "observe": observe, "actions": ACTIONS.tolist(), "linear": TaskConfig.paper().linear_speed,
            "goal": list(world.evaluation_goals[0]), "range_max": LDS01.range_max,
            "picks": np.linspace(0, beams, len(OBSERVED_BEAMS), endpoint=False).astype(int).tolist(),
            "seconds": seconds, "repeats": IRSIM_REPEATS}
    done = subprocess.run([str(python), str(PEER)], input=json.dumps(spec), capture_output=True, text=True)
    lines = [line for line in done.stdout.splitlines() if line.startswith("RESULT ")]
    if done.returncode or not lines:
        raise RuntimeError(f"{python} {PEER.name} failed ({done.returncode}): {done.stderr[-2000:]}")
    return json.loads(lines[-1][len("RESULT "):])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--sizes", type=int, nargs="+", default=[1, 64, 256])
    parser.add_argument("--seconds", type=float, default=1.0, help="target duration of one repeat")
    args = parser.parse_args()
    load = os.getloadavg()[0]
    world = load_world("stage2")
    peers = {"IR-SIM": Path(sys.executable), "IR-SIM-X": irsimx_python()}
    steps_rows, scan_rows, results, versions = [], [], {}, {}
    beams = len(OBSERVED_BEAMS)
    for n in args.sizes:
        ours = arena_steps(world, n, args.seconds, args.repeats)
        numpy_step = arena_steps(world, n, args.seconds, args.repeats, compiled=False)
        theirs = {}  # (peer, way) -> robot-steps/s; None where a way does not apply (batch at N = 1)
        for name, python in peers.items():
            alone = peer(python, world, 1, beams, args.seconds)  # measured again at each N: its spread shows
            versions[name] = alone["version"]
            theirs[name, "independent"] = alone["rate"]
            # at N = 1 both ways are one environment of one robot: measured once
            theirs[name, "one world"] = alone["rate"] if n == 1 else peer(python, world, n, beams,
                                                                          args.seconds)["rate"]
        theirs["IR-SIM-X", "batch"] = None if n == 1 else peer(peers["IR-SIM-X"], world, n, beams, args.seconds,
                                                               batch=True)["rate"]
        results[n] = (ours, theirs)
        steps_rows.append([n, f"{ours:,.0f}", f"{numpy_step:,.0f}", *ratio_cells(ours, theirs.values())])
        print(f"N={n}: agent steps/s arena {ours:,.0f} (numpy step {numpy_step:,.0f}); "
              + "; ".join(f"{p} {how} {v:,.0f} ({ours / v:,.0f}x)" for (p, how), v in theirs.items() if v),
              flush=True)
        ours_scan = arena_scans(world, n, args.seconds, args.repeats)
        scans = [peer(python, world, 1, LDS01.n_beams, args.seconds)["rate"] for python in peers.values()]
        scans.append(None if n == 1 else peer(peers["IR-SIM-X"], world, n, LDS01.n_beams, args.seconds,
                                              batch=True)["rate"])
        scan_rows.append([n, f"{ours_scan:,.0f}", *ratio_cells(ours_scan, scans)])
        print(f"N={n}: 360-beam scans/s arena {ours_scan:,.0f}; " + ", ".join(scan_rows[-1][2:]), flush=True)
    verdicts = verdict_lines(results)
    print("\n".join(verdicts))
    sizes = " ".join(str(n) for n in args.sizes)
    command = f".venv/bin/python bench/sim.py --repeats {args.repeats} --sizes {sizes} --seconds {args.seconds}"
    peer_heads = [f"{p} {how}" for p in peers for how in ("independent", "one world")] + ["IR-SIM-X batch"]
    body = "\n\n".join([
        "## Simulator (`sim/vec_env.py`, `sim/step_kernel.py`, `sim/lidar.py`) vs IR-SIM and IR-SIM-X",
        f"Command: `{command}`, started at a load average (1 min) of {load:.1f} on {os.cpu_count()} cores. "
        "One core (OMP/MKL/OpenBLAS threads = 1), rates per CPU second of the process doing the work (the "
        "machine is shared; each peer runs in a process of its own), world `stage2`, median of "
        f"{args.repeats} repeats (peers: {IRSIM_REPEATS}) of about {args.seconds} s.",
        "Compared: *agent steps/s*, one control step of one copy with the 24-beam noisy observation. Arena: "
        "`BatchedNavEnv` with N copies in one batch (plus rewards, termination and auto-reset, random "
        "actions), with its compiled step (the default, `sim/step_kernel.py`) and, for reference, its numpy "
        f"step (`compiled=False`). Peers: IR-SIM {versions['IR-SIM']} and IR-SIM-X {versions['IR-SIM-X']} "
        "(IR-SIM's fork with C++ lidar, collision and kinematics), headless `env.step` plus building each "
        "robot's 26-float observation from its scan, two ways: N *independent* single-robot environments "
        "(their best case; IR-SIM keeps its world in module globals, so each needs a process of its own, "
        "and N of them do per CPU second what one does: one is measured, again at each N) and *one world* "
        "of N unobstructed diff-drive robots (at N = 1 the same thing, measured once); and IR-SIM-X's "
        "*batch* mode (`irsim.make(..., batch_size=N)`, its C++ SIMD world of N robots with shared "
        "obstacles, N > 1), whose lidar has no noise option: the same noise is added in numpy and the "
        "observations are built for the whole batch at once. Ratios: arena's compiled step over each.",
        table(["N", "arena", "arena numpy step"] + [h for head in peer_heads for h in (head, "ratio")], steps_rows),
        "*Scans/s*: one full 360-beam noisy scan; arena: `sim.lidar.scan` of N poses at once; peers: "
        "robot-steps of a single-robot environment (as above: N independent ones) and of IR-SIM-X's batch "
        "of N, with a 360-beam lidar, no observation built.",
        table(["N", "arena"] + [h for head in [f"{p} independent" for p in peers] + ["IR-SIM-X batch"]
                                for h in (head, "ratio")], scan_rows),
        "Targets (agent steps, computed from the rows above):\n\n" + "\n".join(f"- {v}" for v in verdicts),
    ])
    write_section("sim", body)


def ratio_cells(ours: float, theirs) -> list[str]:
    """``rate, ratio`` table cells for each peer's rate (``—`` where a way does not apply)."""
    cells = []
    for value in theirs:
        cells += ["—", "—"] if value is None else [f"{value:,.0f}", ratio_text(ours / value)]
    return cells


def ratio_text(ratio: float) -> str:
    """A ratio with a decimal under 10x (1.3x, not 1x)."""
    return f"{ratio:,.1f}x" if ratio < 10 else f"{ratio:,.0f}x"


def verdict_lines(results: dict) -> list[str]:
    """One line per target, each saying met or missed (or not measured, for a size the run left out)."""

    def met(ok: bool) -> str:
        return "met" if ok else "missed"

    lines = []
    for n, target in ((1, TARGET_AT_1), (256, TARGET_AT_256)):
        if n not in results:
            lines.append(f"N = {n}: >= {target:.0f}x IR-SIM (independent environments): not measured")
            continue
        ours, theirs = results[n]
        ratio = ours / theirs["IR-SIM", "independent"]
        lines.append(f"N = {n}: {ours:,.0f} agent steps/s, {ratio:,.0f}x IR-SIM in independent environments "
                     f"(target >= {target:.0f}x: {met(ratio >= target)}); "
                     f"{ours / theirs['IR-SIM', 'one world']:,.0f}x IR-SIM's one world.")
    if 256 in results:
        ours = results[256][0]
        lines.append(f"N = 256: {ours:,.0f} agent steps/s (target >= {TARGET_STEPS:,}: {met(ours >= TARGET_STEPS)}).")
    ahead = {n: ours / max(v for (p, _), v in theirs.items() if p == "IR-SIM-X" and v)
             for n, (ours, theirs) in results.items()}
    lines.append("Ahead of IR-SIM-X (its fastest way at each N) at every N: "
                 + ", ".join(f"N = {n}: {r:,.1f}x" for n, r in ahead.items())
                 + f" ({met(all(r > 1 for r in ahead.values()))}).")
    return lines


if __name__ == "__main__":
    main()
