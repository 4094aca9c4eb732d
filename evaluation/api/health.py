"""The service's health: up, its version, database backend, runner, running trials, malformed payloads."""

from __future__ import annotations

from fastapi import APIRouter

from domain import __version__
from evaluation.api.deps import READ_NO_QUERY, OptionalRunnerDep, StoreDep, errors
from evaluation.schemas import Health
from wire.subscriber import MALFORMED

router = APIRouter(tags=["service"])


@router.get("/health", dependencies=READ_NO_QUERY, responses=errors(401, 422))
def health(store: StoreDep, runner: OptionalRunnerDep) -> Health:
    return Health(version=__version__, database=store.engine.dialect.name, runner=runner is not None,
                  running_trials=store.running_trial_ids(), malformed=MALFORMED.snapshot())
