"""Live-loop latency: from a received 360-beam LaserScan to the chosen command, single observation.

Times :meth:`agent.live.LivePolicy.decide` (beam selection, the 26-float state via ``domain.task.observe``,
the Q-network forward pass, argmax) with a shipped model, against the bare forward pass as a baseline;
median of ``--repeats`` runs of ``--calls`` calls each. Target: < 1 ms.

    python bench/inference.py
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import numpy as np  # noqa: E402
import torch  # noqa: E402

from agent.live import LivePolicy, state_vector  # noqa: E402
from agent.model_file import load_model  # noqa: E402
from agent.networks import configure_torch_for_cpu  # noqa: E402
from bench.report import table, write_section  # noqa: E402
from domain.task import task_config  # noqa: E402
from domain.world import load_world  # noqa: E402
from sim import lidar  # noqa: E402
from wire import codecs  # noqa: E402


def per_call_ms(fn, calls: int) -> float:
    start = time.perf_counter()
    for _ in range(calls):
        fn()
    return (time.perf_counter() - start) / calls * 1e3


def measure(name: str, scan, pose, goal, calls: int, repeats: int) -> tuple[float, float]:
    """Median ms per call of LivePolicy.decide and of the forward pass alone, for model ``name``."""
    model = load_model(name)
    policy = LivePolicy(model, task_config(model.metadata.get("task", "paper")))
    policy.on_goal(codecs.Pose2DStamped(*goal, 0.0, 0.0, "map"))
    obs = torch.from_numpy(state_vector(scan, pose, goal, policy.reduction))

    def decide():  # fresh inputs each call, as on the robot, so every call runs the network
        policy.on_scan(scan)
        policy.on_pose(*pose)
        decision = policy.decide()
        assert decision.state == "driving", decision
        return decision

    def forward():
        with torch.inference_mode():
            return model.network(obs).argmax(dim=1)

    for fn in (decide, forward):
        per_call_ms(fn, 200)  # warm up
    full = statistics.median(per_call_ms(decide, calls) for _ in range(repeats))
    bare = statistics.median(per_call_ms(forward, calls) for _ in range(repeats))
    return full, bare


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--models", nargs="+", default=["ddqn_stage2", "ddqn_general"])
    ap.add_argument("--calls", type=int, default=2000)
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    configure_torch_for_cpu(1)
    pose, goal = (0.3, -0.2, 0.7), (-1.5, 1.5)
    real = lidar.LidarModel.realistic()  # an LDS-01-shaped scan: zeros for no return
    ranges = lidar.scan(load_world("stage2"), np.array(pose), np.random.default_rng(0), real)
    scan = codecs.decode_scan(codecs.encode_scan(ranges, 0.0, range_min=real.range_min, range_max=real.range_max))
    rows, first = [], None
    for name in args.models:
        full, bare = measure(name, scan, pose, goal, args.calls, args.repeats)
        first = first or full
        reduction = load_model(name).metadata["observation"].get("reduction", "beam")
        rows.append([f"`{name}` ({reduction})", f"{full * 1e3:.0f} us", f"{bare * 1e3:.0f} us ({bare / full:.0%})",
                     f"{full / first:.2f}x"])
    body = ("## Live-loop latency (`python bench/inference.py`)\n\n"
            f"One LDS-01-shaped 360-beam scan (zeros for no return), one torch thread, median of {args.repeats} x "
            f"{args.calls} calls of `LivePolicy.decide` (scan -> command) and of the forward pass alone; target < 1 ms. "
            "The ratio is against the first model in the same run.\n\n"
            + table(["model (scan reduction)", "scan -> command", "forward pass alone", "vs first"], rows)
            + f"\n\nCommand: `.venv/bin/python bench/inference.py --models {' '.join(args.models)}`")
    print(body)
    write_section("inference", body)


if __name__ == "__main__":
    main()
