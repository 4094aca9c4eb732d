"""Live streams (:mod:`evaluation.live_hub`): ``/live/stream`` (SSE), ``/live/state`` (JSON) and ``/live/camera``
(the camera's newest frame) over the runner's hub.

Always mounted; a service without a trial runner, or with a runner that has no live hub, answers 503 saying so.
"""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Depends, Header, HTTPException, Query, Response, status
from pydantic import Field
from sse_starlette import EventSourceResponse

from evaluation.api.deps import NO_RUNNER, READ, READ_NO_QUERY, OptionalRunnerDep, errors
from evaluation.api.query import QueryModel
from evaluation.live_hub import LiveHub
from wire.codecs import DecodeError
from wire.keys import check_namespace

router = APIRouter(prefix="/live", tags=["live"])
LIVE_ERRORS = errors(401, 422, 503)


async def get_hub(runner: OptionalRunnerDep) -> LiveHub:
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
    camera: Annotated[bool, Field(description="also stream the camera's status on new frames (at most 10 a second; "
                                              "the frame itself: GET /api/live/camera)")] = False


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
    return EventSourceResponse(hub.events(robots, query.rate or hub.max_rate, query.scan, last_event_id,
                                          camera=query.camera), ping=15)


@router.get("/state", dependencies=READ, responses=LIVE_ERRORS)
def state(hub: HubDep, query: Annotated[StateQuery, Query()]) -> dict[str, Any]:
    """The latest pose, trial, agent and tracker status (and scan) of every robot."""
    return hub.state(_namespaces(query.robot))


class ImageResponse(Response):
    media_type = "image/jpeg"


IMAGE = {200: {"content": {"image/jpeg": {}, "image/png": {}},
               "description": "the frame as received (JPEG, or PNG); X-Capture-Time: its stamp (UNIX seconds)"}}


@router.get("/camera", dependencies=READ_NO_QUERY, response_class=ImageResponse,
            responses={**IMAGE, **errors(401, 404, 422, 503)})
def camera(hub: HubDep) -> Response:
    """The overhead camera's newest frame (the one the service records from, ``arena serve --camera``)."""
    try:
        image = hub.camera_image()
    except DecodeError as exc:
        raise HTTPException(status.HTTP_404_NOT_FOUND, detail=f"the newest frame on {hub.camera_key} is no "
                                                             f"image: {exc}") from None
    if image is None:
        raise HTTPException(status.HTTP_404_NOT_FOUND, detail=f"no camera frame has come on {hub.camera_key} yet")
    data, media, t = image
    return Response(data, media_type=media, headers={"X-Capture-Time": repr(t), "Cache-Control": "no-store"})
