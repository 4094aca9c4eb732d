"""Simulator step speed of this tree against an earlier revision, in one command (a refactor must not slow it).

Checks out ``--against`` into a temporary git worktree and, alternating the two trees ``--rounds`` times (so a
machine that slows down mid-run hurts both alike), times ``BatchedNavEnv.step`` on stage2 with 1 and 256 copies
under the ideal and the realistic models: robot-steps per CPU second, the median of 5 blocks per round. Each
timing runs in a fresh interpreter whose ``sys.path`` starts at that tree.

    python bench/regression.py --against 9f2f445 [--rounds 3]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from bench.report import table, write_section  # noqa: E402

REPO = Path(__file__).resolve().parent.parent
CASES = [("ideal", 1), ("ideal", 256), ("realistic", 1), ("realistic", 256)]

# Runs inside the tree under test: only names both old and new trees have (sim.vec_env, sim.lidar, sim.kinematics).
PROBE = """
import json, sys, time
import numpy as np
from sim.vec_env import BatchedNavEnv
from sim.lidar import LidarModel
from sim.kinematics import Realism
out = {}
for models, n in %s:
    kw = {"realism": Realism.realistic(), "lidar": LidarModel.realistic()} if models == "realistic" else {}
    env = BatchedNavEnv("stage2", n_envs=n, seed=0, **kw)
    env.reset(seed=0)
    acts = np.random.default_rng(0).integers(0, 5, (100, n))
    steps = 100 if n > 1 else 1000
    for i in range(20):
        env.step(acts[i %% 100])
    rates = []
    for _ in range(5):
        t = time.process_time()
        for i in range(steps):
            env.step(acts[i %% 100])
        rates.append(steps * n / (time.process_time() - t))
    out[f"{models} {n}"] = float(np.median(rates))
print(json.dumps(out))
"""


def probe(tree: Path) -> dict[str, float]:
    code = f"import sys; sys.path.insert(0, {str(tree)!r})\n" + PROBE % repr(CASES)
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                          env={"OMP_NUM_THREADS": "1", "PATH": "/usr/bin:/bin"}, cwd=tree)
    return json.loads(done.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--against", required=True, metavar="REV", help="the earlier revision (commit, tag, branch)")
    parser.add_argument("--rounds", type=int, default=3, help="alternations of the two trees (default 3)")
    args = parser.parse_args()
    rev = subprocess.run(["git", "rev-parse", "--short", args.against], capture_output=True, text=True,
                         check=True, cwd=REPO).stdout.strip()
    head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                          check=True, cwd=REPO).stdout.strip()
    with tempfile.TemporaryDirectory() as tmp:
        old = Path(tmp) / "old"
        subprocess.run(["git", "worktree", "add", "--detach", "-q", str(old), rev], check=True, cwd=REPO)
        try:
            runs: dict[str, list[dict[str, float]]] = {"old": [], "new": []}
            for r in range(args.rounds):
                for label, tree in (("old", old), ("new", REPO)):
                    runs[label].append(probe(tree))
                    print(f"round {r + 1} {label}: {runs[label][-1]}", flush=True)
        finally:
            subprocess.run(["git", "worktree", "remove", "--force", str(old)], check=True, cwd=REPO)
    rows, verdicts = [], []
    for models, n in CASES:
        key = f"{models} {n}"
        o, w = (np.array([run[key] for run in runs[t]]) for t in ("old", "new"))
        ratios = w / o  # round by round: the two trees measured back to back
        rows.append([models, n, f"{np.median(o):,.0f} ({o.min():,.0f}-{o.max():,.0f})",
                     f"{np.median(w):,.0f} ({w.min():,.0f}-{w.max():,.0f})",
                     f"{np.median(ratios):.2f} ({ratios.min():.2f}-{ratios.max():.2f})"])
        slower = ratios.max() < 1.0  # slower in every round, not one unlucky block
        verdicts.append(f"- {models}, {n} copies: "
                        + ("**slower in every round**" if slower else "not slower in every round (within noise)"
                           if ratios.min() < 1.0 else "faster in every round"))
    body = ("## Simulator speed against an earlier revision (`python bench/regression.py`)\n\n"
            f"`BatchedNavEnv.step` on stage2, robot-steps per CPU second (median of 5 blocks per round, then the "
            f"median and range over {args.rounds} rounds that alternate the two trees). Ratio: this tree over "
            f"`{rev}`, round by round.\n\n"
            + table(["models", "copies", f"{rev} (before)", f"{head} (this tree)", "ratio"], rows)
            + "\n\n" + "\n".join(verdicts)
            + f"\n\nCommand: `.venv/bin/python bench/regression.py --against {args.against} --rounds {args.rounds}`")
    write_section("regression", body)


if __name__ == "__main__":
    main()
