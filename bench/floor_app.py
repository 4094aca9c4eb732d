"""The floor of the load benchmark: a bare FastAPI app with one trivial JSON route on each path the benchmark
requests, served like ``arena serve`` serves the service (one uvicorn worker, the same uvicorn configuration,
:func:`evaluation.connection_guard.server_config`). The routes are plain ``def`` like the service's, so
they run on the same thread pool; nothing else (no middleware, no database, no Zenoh).

    .venv/bin/python bench/floor_app.py --port 8100
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import uvicorn
from fastapi import FastAPI

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from evaluation.connection_guard import server_config  # noqa: E402
from evaluation.settings import Settings  # noqa: E402

app = FastAPI()


@app.get("/api/health")
def health() -> dict:
    return {"version": "floor", "database": "none", "runner": False, "running_trials": []}


@app.get("/api/trials")
def trials() -> list:
    return []


@app.get("/api/sessions")
def sessions() -> list:
    return []


@app.get("/api/live/state")
def live_state() -> dict:
    return {"epoch": "floor", "position": 0, "robots": {}}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--port", type=int, required=True)
    args = ap.parse_args()
    uvicorn.Server(server_config(app, Settings(), "127.0.0.1", args.port, log_level="warning", lifespan="on")).run()


if __name__ == "__main__":
    main()
