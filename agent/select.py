"""``arena select``: pick the training snapshot that does best on arenas held apart for that purpose.

DQN's success rate oscillates while it trains, so the last policy of a run is rarely its best. The
``general`` preset keeps a copy every 1000 episodes in ``snapshots/``; this evaluates each (from
``--from-episode`` on) on the *validation* arenas (their own seed family: neither trained on nor part of the
held-out test set), under the realistic models and the default start jitter, and copies the best (most
successes; fewer collisions, then the later snapshot, break ties) to ``--out``. The test set is never used
to choose.
"""

from __future__ import annotations

import re
from pathlib import Path

from agent.eval_jobs import Job, pooled, run_jobs
from agent.run_files import MODEL, SNAPSHOTS


def snapshots(run: Path, from_episode: int = 0) -> list[tuple[int, Path]]:
    """``(episodes, path)`` of a run's snapshots from ``from_episode`` on, oldest first."""
    found = []
    for path in (Path(run) / SNAPSHOTS).glob("model_*.pt"):
        match = re.fullmatch(r"model_(\d+)\.pt", path.name)
        if match and int(match.group(1)) >= from_episode:
            found.append((int(match.group(1)), path))
    return sorted(found)


def select(run: Path, worlds: list, trials: int, from_episode: int = 0, processes: int | None = None):
    """``(best path, [(episodes, path, pooled row)])`` over the run's snapshots."""
    candidates = snapshots(run, from_episode)
    if not candidates:
        raise FileNotFoundError(f"{run}: no snapshots in {SNAPSHOTS}/ from episode {from_episode} on "
                                f"(train with --preset general, or a config with snapshot_every)")
    jobs = [Job(str(path), world, trials) for _, path in candidates for world in worlds]
    rows = iter(run_jobs(jobs, processes))
    scored = [(episodes, path, pooled([next(rows) for _ in worlds])) for episodes, path in candidates]
    best = max(scored, key=lambda s: (s[2]["successes"], -s[2]["collisions"], s[0]))
    return best[1], scored


def select_command(args) -> int:
    from sim.procgen import world_set

    if args.trials < 1:
        raise ValueError(f"--trials must be >= 1, got {args.trials}")
    run = Path(args.run)
    if not (run / MODEL).exists() and not (run / SNAPSHOTS).exists():
        raise FileNotFoundError(f"{run}: not a training run")
    best, scored = select(run, world_set(args.worlds), args.trials, args.from_episode, args.processes)
    print(f"{'snapshot':>10s} {'success':>8s} {'collisions':>10s} {'timeouts':>8s}")
    for episodes, path, row in scored:
        mark = "  <- best" if path == best else ""
        print(f"{episodes:>10d} {100 * row['success_rate']:7.1f}% {row['collisions']:>10d} {row['timeouts']:>8d}{mark}")
    if args.out:
        chosen = next(row for _, path, row in scored if path == best)
        record_selection(best, Path(args.out), {
            "snapshot": best.name,
            "by": f"arena select {run} --worlds {args.worlds} --trials {args.trials} --from-episode {args.from_episode}",
            "candidates": [episodes for episodes, _, _ in scored],
            "validation": f"{args.worlds}: {chosen['trials']} trials per snapshot, realistic models, default jitter",
            "validation_success_rate": round(chosen["success_rate"], 4),
        })
        print(f"copied {best} to {args.out} (metadata 'selected' says how it was chosen)")
    return 0


def record_selection(snapshot: Path, out: Path, selected: dict) -> None:
    """Copy ``snapshot`` to ``out`` with ``selected`` in its metadata, so the file says how it was chosen."""
    from agent.model_file import load_model, save_model

    model = load_model(snapshot)
    out.parent.mkdir(parents=True, exist_ok=True)
    save_model(out, model.network, {**model.metadata, "selected": selected})
