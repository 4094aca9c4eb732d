"""Record a run of ``arena reproduce`` (the paper's experiment through the full pipeline) in BENCHMARKS.md.

    .venv/bin/python bench/reproduce.py [--trials 2] [--speed 1.0]

Runs the command as a user would, then writes its Table-I analogue (from the report's table.json) beside
the paper's real-robot Table I.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from bench.report import table, write_section  # noqa: E402


def _fmt_time(mean, std) -> str:
    return "–" if mean is None else f"{mean:.2f} ± {std:.2f}" if std is not None else f"{mean:.2f}"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=2, help="trials per goal (default 2; the paper used 4)")
    parser.add_argument("--speed", type=float, default=1.0, help="simulation speed factor (default 1.0)")
    parser.add_argument("--port", type=int, default=8790)
    args = parser.parse_args()
    work = Path(tempfile.mkdtemp(prefix="arena-reproduce-"))
    cmd = [sys.executable, "-m", "arena.cli", "reproduce", "--trials", str(args.trials), "--speed", str(args.speed),
           "--port", str(args.port), "--data-dir", str(work / "data"), "--out", str(work / "report"), "--quiet"]
    start = time.monotonic()
    run = subprocess.run(cmd, capture_output=True, text=True)
    wall = time.monotonic() - start
    print(run.stdout[-4000:])
    if run.returncode != 0:
        print(run.stderr[-4000:], file=sys.stderr)
        return run.returncode
    report = json.loads((work / "report" / "table.json").read_text())
    paper = report["paper"]
    rows = []
    for r in report["stats"]["rows"]:
        p = paper.get(f"{r['world']}/{r['algorithm']}", {})
        ci = r["success_ci95"]
        rows.append([r["world"], r["algorithm"].upper(), f"{r['successes']}/{r['trials']}",
                     f"{100 * r['success_rate']:.0f} % [{100 * ci[0]:.0f}–{100 * ci[1]:.0f}]" if ci else "–",
                     _fmt_time(r["episode_time_mean"], r["episode_time_std"]),
                     "–" if r["spl"] is None else f"{r['spl']:.2f}", r["collisions"], r["timeouts"],
                     f"{100 * p['success_rate']:.0f} %" if p else "–",
                     _fmt_time(p.get("episode_time_mean"), p.get("episode_time_std")) if p else "–"])
    fisher = "; ".join(f"{c['world']}: p = {c['p_value']:.2f}" for c in report["stats"]["comparisons"]) or "–"
    body = "\n".join([
        "## The paper's experiment through the full pipeline (`arena reproduce`)",
        "",
        "Virtual robot with the realistic LDS-01 (no return published as 0.0) and actuation models -> rendered camera "
        "(JPEG, 30 frames per simulated second; 1280 x 720, stage 3 1920 x 1080) -> tracker -> live agent (the shipped "
        "`dqn_general` / `ddqn_general`, never trained in any stage) -> evaluation service (collisions judged by "
        f"footprint, stall and scan), {args.trials} trials per goal x 4 goals per world and algorithm, unattended, "
        f"simulation speed x{args.speed}; {wall / 60:.1f} min wall. Episode time is mean ± std over successful "
        "trials in simulated seconds; the success interval is Wilson 95 %. Paper columns: the real-robot Table I.",
        "",
        table(["world", "algo", "successes", "success rate [95 % CI]", "time (s)", "SPL", "collisions", "timeouts",
               "paper success", "paper time (s)"], rows),
        "",
        f"Fisher's exact test, DQN vs DDQN success counts: {fisher}.",
        "",
        f"Command: `.venv/bin/python bench/reproduce.py --trials {args.trials} --speed {args.speed}` "
        f"(runs `arena reproduce --trials {args.trials} --speed {args.speed}`)",
    ])
    write_section("reproduce", body)
    print(f"wrote the reproduce section of BENCHMARKS.md ({wall:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
