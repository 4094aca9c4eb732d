"""Trials: query and read; trajectory (JSON and CSV), event log and camera frames; abort a running trial;
override an outcome; per-trial exports (JSON, MCAP)."""

from __future__ import annotations

import csv
import io
import tempfile
from typing import Annotated

from fastapi import APIRouter, HTTPException, Query, Response, status
from fastapi.responses import StreamingResponse
from starlette.background import BackgroundTask

from evaluation.api.deps import READ, READ_NO_QUERY, WRITE, RunnerDep, StoreDep, TrialId, errors
from evaluation.api.live import IMAGE, ImageResponse
from evaluation.api.query import FrameQuery, TrajectoryQuery, TrialQuery
from evaluation.api.results import CSVResponse
from evaluation.camera import TOPIC as CAMERA_TOPIC
from evaluation.camera import image_of
from evaluation.exports import TrialExport
from evaluation.mcap_export import write_trial_mcap
from evaluation.schemas import AbortRequest, CameraFramesOut, EventOut, OutcomeOverride, SampleOut, TrialOut
from evaluation.store import now
from wire.codecs import DecodeError

router = APIRouter(prefix="/trials", tags=["trials"])
TRAJECTORY_COLUMNS = ["trial_id", "t", "x", "y", "yaw", "source"]


class MCAPResponse(Response):
    media_type = "application/octet-stream"


@router.get("", dependencies=READ, responses=errors(401, 422))
def list_trials(store: StoreDep, query: Annotated[TrialQuery, Query()]) -> list[TrialOut]:
    """Trials filtered by session, world, algorithm, outcome or state, oldest first."""
    return store.list_trials(**query.model_dump())


@router.get("/{trial_id}", dependencies=READ_NO_QUERY, responses=errors(401, 404, 422))
def get_trial(trial_id: TrialId, store: StoreDep) -> TrialOut:
    return store.get_trial(trial_id)


@router.get("/{trial_id}/trajectory", dependencies=READ, responses=errors(401, 404, 422))
def trajectory(trial_id: TrialId, store: StoreDep, query: Annotated[TrajectoryQuery, Query()]) -> list[SampleOut]:
    return store.trajectory(trial_id, query.source)


@router.get("/{trial_id}/trajectory.csv", response_class=CSVResponse, dependencies=READ_NO_QUERY,
            responses=errors(401, 404, 422))
def trajectory_csv(trial_id: TrialId, store: StoreDep) -> CSVResponse:
    """The trial's recorded poses, one row each (``t`` in seconds since the UNIX epoch, metres, radians)."""
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(TRAJECTORY_COLUMNS)
    for s in store.trajectory(trial_id):
        writer.writerow([trial_id, s.t, s.x, s.y, s.yaw, s.source])
    return CSVResponse(out.getvalue(),
                       headers={"Content-Disposition": f'attachment; filename="trial-{trial_id}-trajectory.csv"'})


@router.get("/{trial_id}/events", dependencies=READ_NO_QUERY, responses=errors(401, 404, 422))
def trial_events(trial_id: TrialId, store: StoreDep) -> list[EventOut]:
    store.get_trial(trial_id)
    return store.events(trial_id=trial_id)


@router.get("/{trial_id}/camera", dependencies=READ_NO_QUERY, responses=errors(401, 404, 422))
def camera_frames(trial_id: TrialId, store: StoreDep) -> CameraFramesOut:
    """The capture times of the camera frames the trial recorded (none: recording was off, or no camera)."""
    times, size = store.message_times(trial_id, CAMERA_TOPIC)
    return CameraFramesOut(topic=CAMERA_TOPIC, frames=len(times), bytes=size, times=times)


@router.get("/{trial_id}/camera/frame", dependencies=READ, response_class=ImageResponse,
            responses={**IMAGE, **errors(401, 404, 422)})
def camera_frame(trial_id: TrialId, store: StoreDep, query: Annotated[FrameQuery, Query()]) -> Response:
    """The recorded camera frame captured nearest ``t`` (one frame, at most the CompressedImage cap of 8 MiB)."""
    message = store.message_near(trial_id, CAMERA_TOPIC, query.t)
    if message is None:
        raise HTTPException(status.HTTP_404_NOT_FOUND, detail=f"trial {trial_id} recorded no camera frames")
    try:
        data, media, t = image_of(message.data)
    except DecodeError as exc:  # the recorder stores only frames that decode; a database edited by hand may not
        raise HTTPException(status.HTTP_404_NOT_FOUND, detail=f"trial {trial_id}'s frame at {message.t} is no image: "
                                                             f"{exc}") from None
    return Response(data, media_type=media, headers={"X-Capture-Time": repr(t)})


@router.post("/{trial_id}/abort", status_code=status.HTTP_202_ACCEPTED, dependencies=WRITE,
             responses=errors(401, 404, 409, 422))
def abort_trial(trial_id: TrialId, request: AbortRequest, store: StoreDep, runner: RunnerDep) -> TrialOut:
    """Ask the runner to stop a running trial; it then finishes the trial as ``aborted``."""
    trial = store.get_trial(trial_id)
    if trial.outcome is not None:
        raise HTTPException(status.HTTP_409_CONFLICT, detail=f"trial {trial_id} is finished ({trial.outcome.value})")
    store.add_event("abort_requested", request.operator, trial_id=trial_id, detail={"reason": request.reason})
    runner.abort_trial(trial, request.operator, request.reason)
    return store.get_trial(trial_id)


@router.post("/{trial_id}/outcome", dependencies=WRITE, responses=errors(401, 404, 409, 422))
def override_outcome(trial_id: TrialId, change: OutcomeOverride, store: StoreDep) -> TrialOut:
    """Correct a finished trial's outcome; the automatic decision stays in ``auto_outcome`` and the log."""
    return store.override_outcome(trial_id, change.outcome, change.reason, change.operator)


@router.get("/{trial_id}/export.json", dependencies=READ_NO_QUERY, responses=errors(401, 404, 422))
def export_trial_json(trial_id: TrialId, store: StoreDep) -> TrialExport:
    """The trial with its session, trajectory and event log."""
    trial = store.get_trial(trial_id)
    return TrialExport(generated_at=now(), session=store.get_session(trial.session_id), trial=trial,
                       samples=store.trajectory(trial_id), events=store.events(trial_id=trial_id))


@router.get("/{trial_id}/export.mcap", response_class=MCAPResponse, dependencies=READ_NO_QUERY,
            responses={200: {"description": "MCAP file (ROS 2 messages, opens in Foxglove)"}, **errors(401, 404, 422)})
def export_trial_mcap(trial_id: TrialId, store: StoreDep) -> StreamingResponse:
    """Pose, scan, cmd_vel, goal and camera frames of the trial as ROS 2 messages in an MCAP file."""
    trial = store.get_trial(trial_id)
    out = tempfile.TemporaryFile()  # a trial with video runs to tens of MB: written to disk, streamed from there
    try:
        write_trial_mcap(out, store.get_session(trial.session_id), trial, store.trajectory(trial_id),
                         store.messages(trial_id))
    except BaseException:
        out.close()
        raise
    size = out.tell()
    out.seek(0)
    return StreamingResponse(iter(lambda: out.read(1 << 20), b""), media_type=MCAPResponse.media_type,
                             background=BackgroundTask(out.close),
                             headers={"Content-Disposition": f'attachment; filename="trial-{trial_id}.mcap"',
                                      "Content-Length": str(size)})
