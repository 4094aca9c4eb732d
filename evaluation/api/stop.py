"""The emergency stop: ``POST /api/stop`` (the dashboard's Stop button and Escape key, ``arena stop``)."""

from __future__ import annotations

from fastapi import APIRouter, status

from evaluation.api.deps import WRITE, RunnerDep, errors
from evaluation.schemas import StopOut, StopRequest

router = APIRouter(tags=["safety"])


@router.post("/stop", status_code=status.HTTP_202_ACCEPTED, dependencies=WRITE, responses=errors(401, 409, 422))
def emergency_stop(request: StopRequest, runner: RunnerDep) -> StopOut:
    """Stop one robot (``namespace``) or every robot the service knows, even when its agent hangs: zero Twists
    on its ``cmd_vel`` at once and for the runner's hold time, its agent told to stop, its running trial aborted
    (reason ``emergency_stop``) and its unfinished sessions paused until an operator resumes them
    (``POST /api/sessions/{id}/resume``)."""
    return runner.emergency_stop(request.namespace, request.operator, request.reason)
