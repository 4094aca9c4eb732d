"""Sessions: create, list, read; start their next planned trial; confirm the robot is back at the start, or
have it drive back; resume a paused one."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Body, HTTPException, Query, status

from evaluation.api.deps import READ, READ_NO_QUERY, WRITE, OptionalRunnerDep, RunnerDep, SessionId, SettingsDep, StoreDep, errors
from evaluation.api.query import Page, SessionQuery
from evaluation.schemas import EventOut, OperatorAction, SessionCreate, SessionOut, Slot, TrialOut, TrialStart
from evaluation.store import paused_refusal
from evaluation.worlds import resolve_plan

router = APIRouter(prefix="/sessions", tags=["sessions"])


@router.post("", status_code=status.HTTP_201_CREATED, dependencies=WRITE, responses=errors(401, 422))
def create_session(spec: SessionCreate, store: StoreDep, settings: SettingsDep,
                   runner: OptionalRunnerDep) -> SessionOut:
    """A new evaluation session; its plan defaults to the world's evaluation goals x 4 trials each. With
    ``models`` one session compares several, each trial assigned one by ``order`` (ABBA blocks across goals,
    or a seeded random order), stored with the plan. A runner that follows robots starts following the
    session's robot at once."""
    plan = resolve_plan(spec, settings.worlds_dir)
    session = store.create_session(spec, plan)
    track = getattr(runner, "track", None)
    if track is not None:
        track(session.robot_namespace)
    return session


@router.get("", dependencies=READ, responses=errors(401, 422))
def list_sessions(store: StoreDep, query: Annotated[SessionQuery, Query()]) -> list[SessionOut]:
    return store.list_sessions(**query.model_dump())


@router.get("/{session_id}", dependencies=READ_NO_QUERY, responses=errors(401, 404, 422))
def get_session(session_id: SessionId, store: StoreDep) -> SessionOut:
    return store.get_session(session_id)


@router.get("/{session_id}/trials", dependencies=READ_NO_QUERY, responses=errors(401, 404, 422))
def session_trials(session_id: SessionId, store: StoreDep) -> list[TrialOut]:
    store.get_session(session_id)
    return store.list_trials(session_id=session_id)


@router.get("/{session_id}/events", dependencies=READ, responses=errors(401, 404, 422))
def session_events(session_id: SessionId, store: StoreDep, page: Annotated[Page, Query()]) -> list[EventOut]:
    store.get_session(session_id)
    return store.events(session_id=session_id, limit=page.limit, offset=page.offset)


@router.post("/{session_id}/trials", status_code=status.HTTP_201_CREATED, dependencies=WRITE,
             responses=errors(401, 404, 409, 422))
def start_trial(session_id: SessionId, store: StoreDep, runner: RunnerDep,
                start: Annotated[TrialStart | None, Body()] = None) -> TrialOut:
    """Start a planned trial (default: the session's next slot) on the runner: publishes the goal."""
    session = store.get_session(session_id)
    if session.paused is not None:
        raise HTTPException(status.HTTP_409_CONFLICT,
                            detail=paused_refusal(session_id, session.paused.reason, session.paused.by))
    start = start or TrialStart()
    if (start.goal_index is None) != (start.repetition is None):
        raise HTTPException(status.HTTP_422_UNPROCESSABLE_CONTENT, detail="give both goal_index and repetition, or neither")
    if start.goal_index is None:
        if session.next_slot is None:
            raise HTTPException(status.HTTP_409_CONFLICT, detail=f"session {session_id} has run its whole plan "
                                f"({session.trials_planned} trials)")
        slot = session.next_slot
    else:
        slot = Slot(goal_index=start.goal_index, repetition=start.repetition)
        if slot not in session.plan.slots():
            raise HTTPException(status.HTTP_422_UNPROCESSABLE_CONTENT, detail=f"goal {slot.goal_index} repetition "
                                f"{slot.repetition} is not in the plan ({len(session.plan.goals)} goals x "
                                f"{session.plan.trials_per_goal} trials)")
    return runner.start_trial(session, slot, start.operator)


@router.post("/{session_id}/confirm-start", status_code=status.HTTP_201_CREATED, dependencies=WRITE,
             responses=errors(401, 404, 409, 422))
def confirm_at_start(session_id: SessionId, action: OperatorAction, store: StoreDep,
                     runner: OptionalRunnerDep) -> EventOut:
    """The operator confirms the robot is back at the start pose (logged; passed to the runner if any)."""
    session = store.get_session(session_id)
    if runner is not None:
        runner.confirm_at_start(session, action.operator)
    return store.add_event("robot_at_start", action.operator, session_id=session_id, detail={"note": action.note})


@router.post("/{session_id}/resume", dependencies=WRITE, responses=errors(401, 404, 409, 422))
def resume_session(session_id: SessionId, action: OperatorAction, store: StoreDep,
                   runner: OptionalRunnerDep) -> SessionOut:
    """Lift a session's pause (after an emergency stop or a low battery): trials may start again. Refused (409)
    when it is not paused, or while its robot's battery is still under the pause voltage."""
    session = store.get_session(session_id)
    if session.paused is None:
        raise HTTPException(status.HTTP_409_CONFLICT, detail=f"session {session_id} is not paused")
    if runner is None:
        return store.resume_session(session_id, action.operator, action.note)
    return runner.resume_session(session, action.operator, action.note)

@router.post("/{session_id}/return", status_code=status.HTTP_202_ACCEPTED, dependencies=WRITE,
             responses=errors(401, 404, 409, 422))
def return_to_start(session_id: SessionId, action: OperatorAction, store: StoreDep, runner: RunnerDep) -> EventOut:
    """Have the session's robot drive itself back to the start now (a runner started with --return-to-start or
    --sim --no-teleport); answers at once: the drive ends in event robot_returned or return_stopped, and the
    live stream's ``return`` channel follows it."""
    session = store.get_session(session_id)
    request = getattr(runner, "request_return", None)
    if request is None:
        raise HTTPException(status.HTTP_409_CONFLICT, detail="this trial runner does not drive robots back")
    request(session)
    return store.add_event("return_requested", action.operator, session_id=session_id, detail={"note": action.note})
