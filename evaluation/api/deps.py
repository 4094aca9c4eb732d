"""Shared pieces of the routes: the app's settings, store and runner as dependencies, access levels, documented
errors.

Dependencies that do no I/O (these, the access checks of :mod:`evaluation.auth`, :func:`evaluation.api.query.no_query`)
are ``async def``: FastAPI runs a plain ``def`` dependency on its thread pool, a hop through another thread and
back for each one on each request, which under load waits its turn for the interpreter (the runner's threads
share it) several times a request."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import Depends, HTTPException, Path, Request, status
from pydantic import BaseModel

from evaluation.api.query import no_query
from evaluation.auth import require_read_access, require_token
from evaluation.runner_protocol import TrialRunner
from evaluation.schemas import MAX_ID
from evaluation.settings import Settings
from evaluation.store import Store

READ = [Depends(require_read_access)]  # routes with a query model (evaluation.api.query) of their own
READ_NO_QUERY = [*READ, Depends(no_query)]  # routes that take no query parameter: any is refused
WRITE = [Depends(require_token), Depends(no_query)]  # no write takes query parameters

NO_RUNNER = "no trial runner is attached to this service (it was started with --no-runner)"


class ErrorOut(BaseModel):
    detail: str


class InvalidOut(BaseModel):
    """A message, or FastAPI's list of field errors (each with ``loc``, ``msg``, ``type``)."""

    detail: str | list[dict[str, Any]]


def errors(*codes: int) -> dict[int | str, dict]:
    text = {401: "missing or wrong API token", 404: "no such session or trial",
            409: "the data's or the robot's state forbids this now", 422: "invalid input",
            503: "no trial runner is attached to this service"}
    return {code: {"model": InvalidOut if code == 422 else ErrorOut, "description": text[code]} for code in codes}


async def get_settings(request: Request) -> Settings:
    """The settings the app was built with."""
    return request.app.state.settings


async def get_store(request: Request) -> Store:
    """The store the app's lifespan opened (or was given)."""
    return request.app.state.store


async def get_optional_runner(request: Request) -> TrialRunner | None:
    return request.app.state.runner


async def get_runner(runner: Annotated[TrialRunner | None, Depends(get_optional_runner)]) -> TrialRunner:
    if runner is None:
        raise HTTPException(status.HTTP_409_CONFLICT, detail=f"{NO_RUNNER}: trials cannot be started or aborted here")
    return runner


SettingsDep = Annotated[Settings, Depends(get_settings)]
StoreDep = Annotated[Store, Depends(get_store)]
RunnerDep = Annotated[TrialRunner, Depends(get_runner)]
OptionalRunnerDep = Annotated[TrialRunner | None, Depends(get_optional_runner)]
SessionId = Annotated[int, Path(ge=1, le=MAX_ID, description="session id")]
TrialId = Annotated[int, Path(ge=1, le=MAX_ID, description="trial id")]
