"""One IR-SIM measurement of bench/sim.py, run as its own process: robot-steps per CPU second of this process.

It imports nothing of arena, so it runs under IR-SIM (``ir-sim``, the bench extra) or IR-SIM-X (``irsim-x``,
which installs the same ``irsim`` package and so lives in a virtual environment of its own). Reads one JSON
spec on stdin and prints one JSON line, prefixed ``RESULT``:

* ``config``: the IR-SIM world (the YAML's content): one robot, or N non-interacting robots;
* ``observe``: also build each robot's 26-float observation from its scan (``picks``, ``goal``, ``range_max``);
* ``actions``: the angular speeds a random action picks from, at ``linear`` m/s;
* ``seconds``, ``repeats``: as :func:`rate`.

* ``batch``: IR-SIM-X's batch mode instead (``irsim.make(..., batch_size=N)``, its C++ SIMD world of N robots
  with shared obstacles, ``batch_obstacles``); its lidar has no noise option, so the noise (``noise`` m) is
  added here, and the observations are built for the whole batch at once.

One environment per process: IR-SIM keeps the world its lidars and collision checks see in module globals
(``irsim.config.env_param``), which the last environment made overwrites, so environments cannot share a
process. N independent environments are N such processes; per CPU second they do what one does.
"""

from __future__ import annotations

import json
import math
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

for _var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
    os.environ.setdefault(_var, "1")  # single thread, before numpy loads

import numpy as np  # noqa: E402
import yaml  # noqa: E402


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


def measure(spec: dict) -> dict:
    import irsim

    if spec.get("batch"):
        return {"rate": measure_batch(spec), "version": getattr(irsim, "__version__", "?")}

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "world.yaml"
        path.write_text(yaml.safe_dump(spec["config"]))
        env = irsim.make(str(path), display=False, disable_all_plot=True, log_level="ERROR", seed=0)
    robots = len(env.robot_list)
    rng = np.random.default_rng(0)
    actions, linear = np.asarray(spec["actions"]), spec["linear"]
    goal, picks = np.asarray(spec["goal"]), np.asarray(spec["picks"], dtype=int)
    observe, range_max = spec["observe"], spec["range_max"]

    def run(k: int) -> None:
        for _ in range(k):
            w = actions[rng.integers(0, len(actions), robots)]
            env.step([np.array([[linear], [wi]]) for wi in w])
            if observe:
                for robot in env.robot_list:
                    x, y, yaw = robot.state[:3, 0]
                    ranges = np.minimum(robot.get_lidar_scan()["ranges"][picks], range_max)
                    heading = (math.atan2(goal[1] - y, goal[0] - x) - yaw + math.pi) % (2 * math.pi) - math.pi
                    np.r_[ranges, heading, math.hypot(*(goal - (x, y)))].astype(np.float32)

    steps = rate(run, robots, spec["seconds"], spec["repeats"])
    return {"rate": steps, "version": getattr(irsim, "__version__", "?")}


def measure_batch(spec: dict) -> float:
    import irsim

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "world.yaml"
        path.write_text(yaml.safe_dump(spec["config"]))
        env = irsim.make(str(path), batch_size=spec["robots"])
    for obstacle in spec["batch_obstacles"]:
        env.add_obstacle(obstacle)
    n, rng = spec["robots"], np.random.default_rng(0)
    actions, sigma = np.asarray(spec["actions"], dtype=np.float32), np.float32(spec["noise"])
    goal, picks = np.asarray(spec["goal"]), np.asarray(spec["picks"], dtype=int)
    observe, range_max = spec["observe"], spec["range_max"]
    command = np.zeros((n, 3), dtype=np.float32)  # (v, v_y, w) per robot
    command[:, 0] = spec["linear"]

    def run(k: int) -> None:
        for _ in range(k):
            command[:, 2] = actions[rng.integers(0, len(actions), n)]
            env.step(command)
            ranges = env.get_lidar_scan()
            ranges += sigma * rng.standard_normal(ranges.shape, dtype=np.float32)
            if observe:
                x, y, yaw = env.get_robot_state()[:, :, 0].T
                dx, dy = goal[0] - x, goal[1] - y
                heading = (np.arctan2(dy, dx) - yaw + np.pi) % (2 * np.pi) - np.pi
                np.column_stack([np.minimum(ranges[:, picks], range_max), heading, np.hypot(dx, dy)]).astype(np.float32)

    return rate(run, n, spec["seconds"], spec["repeats"])


if __name__ == "__main__":
    print("RESULT " + json.dumps(measure(json.load(sys.stdin))), flush=True)
