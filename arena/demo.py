"""``arena demo``: the main job on embedded defaults. The virtual robot (realistic LDS-01 and actuation) with
its camera in stage 2, the tracker on those frames, the shipped general DDQN model (trained in generated
arenas, never in stage 2) driving from the tracker's pose, and the evaluation service with the dashboard;
one unattended session of the paper's protocol, its Table-I row printed, then the dashboard keeps serving
until Ctrl-C. With ``--secure`` the parts join a local router with a password per role and access control
instead of the open loopback mesh. With ``--models dqn_general ddqn_general`` the one session compares
both, counterbalanced, the agent holding both."""

from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from pathlib import Path

from arena.pipeline import Pipeline
from arena.processes import arena_argv
from evaluation.runner_options import camera_rate
from wire.options import add_zenoh_args, zenoh_argv, zenoh_options


def add_pipeline_args(p: argparse.ArgumentParser, data_dir: str = "data/demo") -> None:
    p.add_argument("--speed", type=float, default=1.0,
                   help="simulation speed factor vs. real time (default 1.0; higher where the machine keeps up)")
    p.add_argument("--port", type=int, default=8000, help="dashboard and API port on 127.0.0.1 (default 8000)")
    p.add_argument("--data-dir", type=Path, default=Path(data_dir),
                   help=f"where the database, token and camera model go (default {data_dir})")
    p.add_argument("--quiet", action="store_true", help="don't echo the parts' output")
    p.add_argument("--ideal", action="store_true",
                   help="the virtual robot with the paper's ideal sensor and actuation instead of the realistic models")
    add_zenoh_args(p)


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("demo", help="run the whole system on one machine and an unattended session (the main job)",
                       description=__doc__)
    p.add_argument("--world", default="stage2", help="world (default stage2)")
    p.add_argument("--algo", choices=["dqn", "ddqn"], default="ddqn", help="algorithm of the shipped model (default ddqn)")
    p.add_argument("--model", help="model to drive with (default: the shipped ALGO_general; e.g. ddqn_stage2 for "
                                   "the model trained in stage 2)")
    p.add_argument("--models", nargs="+", metavar="MODEL",
                   help="several models in one counterbalanced session instead (e.g. --models dqn_general "
                        "ddqn_general): the agent holds them all and the service picks each trial's model")
    p.add_argument("--order", choices=["abba", "random"], default="abba",
                   help="with --models: ABBA blocks across goals, or a seeded random order (default abba)")
    p.add_argument("--trials", type=int, default=4, help="trials per evaluation goal (default 4, as in the paper); "
                                                         "with --models, per goal and model")
    p.add_argument("--exit", action="store_true", help="stop when the session is done instead of serving until Ctrl-C")
    p.add_argument("--no-teleport", action="store_true",
                   help="don't reset the virtual robot between trials: it drives itself back to the start, as a real "
                        "robot does with `arena serve --return-to-start` (arena serve --sim --no-teleport)")
    p.add_argument("--foxglove", nargs="?", type=int, const=8765, metavar="PORT",
                   help="also serve the live data to Foxglove (`arena foxglove`) on ws://127.0.0.1:PORT (default 8765)")
    p.add_argument("--record-camera", type=camera_rate, metavar="off|RATE",
                   help="camera frames per second each trial stores (passed to `arena serve`; default: 10); off: none")
    add_pipeline_args(p)
    p.set_defaults(func=run_demo)


def zenoh_flags(args: argparse.Namespace) -> tuple[list[str], list[str]]:
    """The Zenoh flags as (for every part, for the evaluation service alone): each part listening on the one
    ``--listen`` endpoint would collide, so the service listens and the others join it as usual. ``--secure``
    keeps its passwords in DATA_DIR/zenoh-secure unless ``--secure-dir`` says."""
    opts = zenoh_options(args)
    if opts.secure and not args.secure_dir:
        opts.secure = str(args.data_dir / "zenoh-secure")
    return zenoh_argv(replace(opts, listen=[])), [f for ep in opts.listen for f in ("--listen", ep)]


def stats_table(rows: list[dict], title: str) -> str:
    """Rows of the service's ``/api/stats`` as Table-I text (``domain.stats.format_table``)."""
    from domain.stats import TableRow, format_table

    return format_table([(f"{r['world']} {r['algorithm'].upper()}", TableRow.from_dict(r)) for r in rows], title=title)


def model_refs(names: list[str]) -> list:
    """The session's models: each labelled with the algorithm its file records (loaded here once, on the CPU)."""
    from agent.model_file import load_model
    from evaluation.schemas import ModelRef

    return [ModelRef(model_id=name, algorithm=load_model(name).algorithm) for name in names]


def start_secure_router(pipe: Pipeline, every_part: list[str]) -> None:
    """``arena router --secure`` as the pipeline's first part (so stopped last), the one every part joins."""
    child = pipe.group.start("router", arena_argv("router", *every_part))
    pipe.group.wait_for_line(child, "listening on", 30.0)
    pipe.live["router"] = child


def run_demo(args: argparse.Namespace) -> int:
    from wire.lifecycle import Shutdown

    if args.trials < 1:
        raise ValueError("--trials must be at least 1")
    if args.models and args.model:
        raise ValueError("give --model for one model or --models for several, not both")
    shutdown = Shutdown()
    model = args.models or args.model or f"{args.algo}_general"
    refs = model_refs(args.models) if args.models else ()
    label = "+".join(r.algorithm for r in refs) if refs else args.algo
    every_part, service_only = zenoh_flags(args)
    with Pipeline(args.data_dir, port=args.port, speed=args.speed, zenoh=every_part, echo=not args.quiet) as pipe:
        if args.secure:
            start_secure_router(pipe, every_part)
            print(f"==> secure Zenoh network: a part joins it only with {' '.join(every_part)} (passwords there, 0600)",
                  flush=True)
        held = ", ".join(model) if refs else model
        print(f"==> starting the evaluation service, virtual robot + camera ({args.world}), tracker, agent ({held})", flush=True)
        record = [] if args.record_camera is None else ["--record-camera", f"{args.record_camera:g}" if args.record_camera
                                                        else "off"]
        pipe.start_service(extra=[*service_only, *record, *(["--no-teleport"] if args.no_teleport else [])])
        pipe.start_scene(args.world, ideal=args.ideal)
        pipe.start_agent(model)
        url = f"http://127.0.0.1:{args.port}/"
        print(f"==> dashboard: {url}  (token in {args.data_dir / 'token'})", flush=True)
        if args.foxglove is not None:
            pipe.start_foxglove(args.foxglove, args.world)
            print(f"==> Foxglove: open a Foxglove WebSocket connection to ws://127.0.0.1:{args.foxglove} "
                  "(layout: deploy/foxglove/arena-layout.json)", flush=True)
        session = pipe.run_session(name=f"demo {label} {Path(args.world).stem}", world=args.world,
                                   algorithm=args.algo, model=held, trials_per_goal=args.trials,
                                   progress=lambda d, n: print(f"==> trials done: {d}/{n}", flush=True), stop=shutdown,
                                   models=refs, order=args.order)
        stats = pipe.stats(session.id)
        print("\n" + stats_table(stats["rows"], "Table I (this session):"), flush=True)
        print(f"\nTrials, trajectories and downloads: {url}  (session {session.id})")
        print(f"Table as CSV / LaTeX: {url}api/stats/table.csv?session_id={session.id}  .../table.tex", flush=True)
        if args.exit:
            return 0
        print("Serving until Ctrl-C.", flush=True)
        shutdown.wait()
        print("\nshutting down", file=sys.stderr)
    return 0
