"""The evaluation service's FastAPI app: sessions, trials, statistics and exports over HTTP.

``app_factory(settings, runner=None)`` builds it. At creation it opens (and migrates) the database and
marks trials that were running when the service last stopped as ``interrupted``, so create a runner idle
and let the API start trials. OpenAPI docs at ``/docs``; the dashboard (``web/static``) at ``/``.
"""

from __future__ import annotations

import logging
import math
from contextlib import asynccontextmanager
from typing import Literal

from fastapi import Depends, FastAPI, Request, status
from fastapi.concurrency import run_in_threadpool
from fastapi.encoders import jsonable_encoder
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse, RedirectResponse
from fastapi.staticfiles import StaticFiles
from pydantic import BaseModel, Field

from domain import __version__
from domain.world import WorldError
from evaluation import dashboard_api, runs_api
from evaluation.api import results, sessions, trials
from evaluation.api.deps import READ, errors
from evaluation.api.strict import install_strict_openapi, reject_unknown_query
from evaluation.auth import ensure_token
from evaluation.errors import Conflict, Invalid, NotFound
from evaluation.runner_protocol import RunnerError, TrialRunner
from evaluation.settings import Settings
from evaluation.store import Store
from web import routes as dashboard_routes
from wire.subscriber import MALFORMED

log = logging.getLogger(__name__)

DESCRIPTION = """Evaluation service of arena: navigation trials of DQN/DDQN TurtleBot3 policies.

Requests that start a trial, move the robot or change stored data need `Authorization: Bearer <token>`
(the token is printed at first start and stored in the data directory). Reads are open to loopback clients.
"""
ERROR_STATUS = {NotFound: status.HTTP_404_NOT_FOUND, Conflict: status.HTTP_409_CONFLICT,
                RunnerError: status.HTTP_409_CONFLICT, Invalid: status.HTTP_422_UNPROCESSABLE_CONTENT,
                WorldError: status.HTTP_422_UNPROCESSABLE_CONTENT}


class Health(BaseModel):
    status: Literal["ok"] = "ok"
    version: str
    database: str
    runner: bool
    running_trials: list[int]
    malformed: dict[str, int] = Field(description="payloads rejected as malformed, per Zenoh key")


def _error_handler(code: int):
    async def handler(request: Request, exc: Exception) -> JSONResponse:
        return JSONResponse({"detail": str(exc)}, status_code=code)

    return handler


def _json_safe(value: object) -> object:
    """Echoed input may hold NaN or infinity, which JSON cannot carry: send those as text."""
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_json_safe(v) for v in value]
    return value


async def _validation_error(request: Request, exc: RequestValidationError) -> JSONResponse:
    detail = _json_safe(jsonable_encoder(exc.errors()))
    return JSONResponse({"detail": detail}, status_code=status.HTTP_422_UNPROCESSABLE_CONTENT)


def app_factory(settings: Settings, runner: TrialRunner | None = None, store: Store | None = None) -> FastAPI:
    """The app over ``store`` (default: opened from ``settings.database_url``; closed with the app)."""
    own_store = store is None
    store = store or Store.open(settings.database_url)
    interrupted = store.interrupt_running_trials()
    if interrupted:
        log.warning("marked trials %s interrupted: they were running when the service last stopped", interrupted)
    token = settings.token or ensure_token(settings.token_path)

    @asynccontextmanager
    async def lifespan(app: FastAPI):
        yield
        if runner is not None:
            await run_in_threadpool(runner.close)
        if own_store:
            store.close()

    app = FastAPI(title="arena evaluation service", version=__version__, description=DESCRIPTION, lifespan=lifespan,
                  dependencies=[Depends(reject_unknown_query)])
    install_strict_openapi(app)
    app.state.settings, app.state.store, app.state.runner, app.state.token = settings, store, runner, token
    for exc_type, code in ERROR_STATUS.items():
        app.add_exception_handler(exc_type, _error_handler(code))
    app.add_exception_handler(RequestValidationError, _validation_error)
    for module in (sessions, trials, results, dashboard_api, runs_api):
        app.include_router(module.router, prefix="/api")
    if getattr(runner, "router", None) is not None:
        app.include_router(runner.router, prefix="/api")

    @app.get("/api/health", tags=["service"], dependencies=READ, responses=errors(401))
    def health() -> Health:
        return Health(version=__version__, database=store.engine.dialect.name, runner=runner is not None,
                      running_trials=[t.id for t in store.list_trials(state="running")],
                      malformed=MALFORMED.snapshot())

    if settings.static_dir is not None and settings.static_dir.is_dir():
        app.include_router(dashboard_routes.router)  # the Plotly bundle, before the catch-all mount
        app.mount("/", StaticFiles(directory=settings.static_dir, html=True), name="dashboard")
    else:
        @app.get("/", include_in_schema=False)
        def index() -> RedirectResponse:
            return RedirectResponse("/docs")

    return app
