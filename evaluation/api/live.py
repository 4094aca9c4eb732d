"""Live streams (:mod:`evaluation.live_hub`): ``/live/stream`` (SSE) and ``/live/state`` (JSON) over the runner's hub.

Always mounted; a service without a trial runner, or with a runner that has no live hub, answers 503 saying so.
"""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Depends, Header, HTTPException, Query, status
from pydantic import Field
from sse_starlette import EventSourceResponse

from evaluation.api.deps import NO_RUNNER, READ, OptionalRunnerDep, errors
from evaluation.api.query import QueryModel
from evaluation.live_hub import LiveHub
from wire.keys import check_namespace

router = APIRouter(prefix="/live", tags=["live"])
LIVE_ERRORS = errors(401, 422, 503)


def get_hub(runner: OptionalRunnerDep) -> LiveHub:
    """The runner's live hub (``runner.hub``)."""
    hub = getattr(runner, "hub", None)
    if hub is None:
        raise HTTPException(status.HTTP_503_SERVICE_UNAVAILABLE, detail=f"{NO_RUNNER}: no live data")
    return hub


HubDep = Annotated[LiveHub, Depends(get_hub)]


class StateQuery(QueryModel):
    robot: Annotated[list[str] | None, Field(description="only these robot namespaces (repeatable; default all)")] = None


class StreamQuery(StateQuery):
    rate: Annotated[float | None, Field(gt=0, description="events per second per robot (default and most: the "
                                                          "service's --live-rate, 15)")] = None
    scan: Annotated[bool, Field(description="also stream decimated laser scans")] = False


LastEventId = Annotated[str | None, Header(max_length=64, description="resume after this event (replays the trail)")]


def _namespaces(robot: list[str] | None) -> set[str] | None:
    if not robot:
        return None
    try:
        return {check_namespace(ns) for ns in robot}
    except ValueError as exc:
        raise HTTPException(status.HTTP_422_UNPROCESSABLE_CONTENT, detail=str(exc)) from None


@router.get("/stream", dependencies=READ, response_class=EventSourceResponse, responses=LIVE_ERRORS)
async def stream(hub: HubDep, query: Annotated[StreamQuery, Query()],
                 last_event_id: LastEventId = None) -> EventSourceResponse:
    """Server-sent events of the robots' poses, trails, trials, agents and trackers (see :mod:`evaluation.live_hub`)."""
    robots = _namespaces(query.robot)
    return EventSourceResponse(hub.events(robots, query.rate or hub.max_rate, query.scan, last_event_id), ping=15)


@router.get("/state", dependencies=READ, responses=LIVE_ERRORS)
def state(hub: HubDep, query: Annotated[StateQuery, Query()]) -> dict[str, Any]:
    """The latest pose, trial, agent and tracker status (and scan) of every robot."""
    return hub.state(_namespaces(query.robot))
