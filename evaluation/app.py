"""The evaluation service's FastAPI app: sessions, trials, statistics and exports over HTTP.

``app_factory(settings, runner=None, store=None, make_runner=None, announce=None)`` builds it; building does
no I/O. Its lifespan does the start-up: it opens (and migrates) the database unless given a store, marks
trials that were running when the service last stopped as ``interrupted`` (so create a runner idle and let
the API start trials), resolves the API token, creates the runner with ``make_runner(store, settings)`` (its
Zenoh session) unless given one, then calls ``announce(store)``. On shutdown it closes the runner, and the
store if it opened it. A start-up error is kept in ``app.state.startup_error`` for ``arena serve`` to report.

Routers: one module per resource in :mod:`evaluation.api`, all under ``/api``; the dashboard (``web/static``)
at ``/`` (:mod:`web.routes`). OpenAPI docs at ``/docs`` (:mod:`evaluation.api_docs`). In front of them
(:mod:`evaluation.http_guard`): the security headers, the Host check (when ``settings.allowed_hosts`` is set, as
``arena serve`` does) and the body limit, in that order, so none of them waits for routing or the token.
Error answers never echo more than a short prefix of the input, and never fail on text that is not valid
Unicode (a JSON ``"\\ud800"``).
"""

from __future__ import annotations

import json
import logging
from collections.abc import Callable
from contextlib import asynccontextmanager

from fastapi import FastAPI, Request, status
from fastapi.concurrency import run_in_threadpool
from fastapi.encoders import jsonable_encoder
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse

from domain import __version__
from domain.json_safe import finite
from domain.world import WorldError
from evaluation.api import health, live, results, runs, sessions, stop, trials, worlds
from evaluation.api.openapi import install_strict_openapi
from evaluation.api.query import UNKNOWN_QUERY
from evaluation.api_docs import install_api_docs
from evaluation.auth import ensure_token
from evaluation.errors import Conflict, Invalid, NotFound
from evaluation.http_guard import BodyLimit, SecurityHeaders, TrustedHosts
from evaluation.runner_protocol import RunnerError, TrialRunner
from evaluation.settings import Settings
from evaluation.store import Store
from web.routes import mount_dashboard

log = logging.getLogger(__name__)

DESCRIPTION = """Evaluation service of arena: navigation trials of DQN/DDQN TurtleBot3 policies.

Requests that start a trial, move the robot or change stored data need `Authorization: Bearer <token>`
(the token is printed at first start and stored in the data directory). Reads are open to loopback clients.
"""
ERROR_STATUS = {NotFound: status.HTTP_404_NOT_FOUND, Conflict: status.HTTP_409_CONFLICT,
                RunnerError: status.HTTP_409_CONFLICT, Invalid: status.HTTP_422_UNPROCESSABLE_CONTENT,
                WorldError: status.HTTP_422_UNPROCESSABLE_CONTENT}
ROUTERS = (sessions, trials, results, stop, worlds, runs, live, health)  # modules of evaluation.api, under /api
RunnerFactory = Callable[[Store, Settings], TrialRunner | None]
ECHO_CHARS = 100  # of the offending input a 422 repeats


def _sendable(value):
    """``value`` with unpaired surrogates in its text written as ``\\udXXX`` (UTF-8 cannot carry them)."""
    if isinstance(value, str):
        return value.encode("utf-8", "backslashreplace").decode("utf-8")
    if isinstance(value, dict):
        return {_sendable(k): _sendable(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_sendable(v) for v in value]
    return value


def _short(value):
    """Echoed input cut to :data:`ECHO_CHARS` (as JSON text when it is not a string)."""
    text = value if isinstance(value, str) else json.dumps(value)
    if len(text) <= ECHO_CHARS:
        return value
    return text[:ECHO_CHARS] + f"... ({len(text)} characters)"


def _error_handler(code: int):
    async def handler(request: Request, exc: Exception) -> JSONResponse:
        return JSONResponse({"detail": _sendable(str(exc))}, status_code=code)

    return handler


async def _validation_error(request: Request, exc: RequestValidationError) -> JSONResponse:
    errors = exc.errors()
    unknown = next((e for e in errors if e["type"] == UNKNOWN_QUERY), None)
    if unknown is not None:  # one line naming them and the expected ones
        detail = unknown["msg"]
    else:  # echoed NaN or inf input is sent as text
        detail = [{**e, "input": _short(e["input"])} if "input" in e else e
                  for e in finite(jsonable_encoder(errors), as_text=True)]
    return JSONResponse({"detail": _sendable(detail)}, status_code=status.HTTP_422_UNPROCESSABLE_CONTENT)


def app_factory(settings: Settings | None = None, runner: TrialRunner | None = None, store: Store | None = None,
                make_runner: RunnerFactory | None = None, announce: Callable[[Store], None] | None = None) -> FastAPI:
    """The app over ``store`` (default: opened from ``settings.database_url`` at start-up, closed at shutdown)
    with ``runner`` or the one ``make_runner`` creates at start-up (None: no runner); ``announce(store)`` is
    called once start-up is done."""
    if runner is not None and make_runner is not None:
        raise ValueError("give a runner or a runner factory, not both")
    settings = settings or Settings()

    @asynccontextmanager
    async def lifespan(app: FastAPI):
        opened = attached = None
        try:
            app.state.startup_error = None
            if store is None:
                opened = Store.open(settings.database_url)
            app.state.store = the_store = store or opened
            interrupted = the_store.interrupt_running_trials()
            if interrupted:
                log.warning("marked trials %s interrupted: they were running when the service last stopped",
                            interrupted)
            app.state.token = settings.token or ensure_token(settings.token_path)
            app.state.runner = attached = runner if make_runner is None else make_runner(the_store, settings)
            if announce is not None:
                announce(the_store)
        except BaseException as exc:
            app.state.startup_error = exc
            if make_runner is not None and attached is not None:
                await run_in_threadpool(attached.close)
            if opened is not None:
                opened.close()
            raise
        try:
            yield
        finally:
            if attached is not None:
                await run_in_threadpool(attached.close)
            if opened is not None:
                opened.close()

    app = FastAPI(title="arena evaluation service", version=__version__, description=DESCRIPTION, lifespan=lifespan,
                  docs_url=None, redoc_url=None)
    install_strict_openapi(app)
    app.state.settings = settings
    for exc_type, code in ERROR_STATUS.items():
        app.add_exception_handler(exc_type, _error_handler(code))
    app.add_exception_handler(RequestValidationError, _validation_error)
    for module in ROUTERS:
        app.include_router(module.router, prefix="/api")
    install_api_docs(app)
    mount_dashboard(app, settings.static_dir)
    app.add_middleware(BodyLimit, max_bytes=settings.max_body_bytes, timeout_s=settings.body_timeout_s)
    if settings.allowed_hosts is not None:
        app.add_middleware(TrustedHosts, allowed_hosts=settings.allowed_hosts)
    app.add_middleware(SecurityHeaders)  # outermost: on the refusals above too
    return app
