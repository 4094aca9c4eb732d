"""Statistics (Table I and beyond) and bulk exports."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Query
from fastapi.responses import HTMLResponse, PlainTextResponse

from evaluation import battery_stats, stats, table_export
from evaluation.api.deps import READ, StoreDep, errors
from evaluation.api.query import EventQuery, PlanQuery, ResultFilter
from evaluation.exports import Export, trials_csv
from evaluation.schemas import EventOut
from evaluation.store import Store, now

router = APIRouter(tags=["results"])
READ_ERRORS = errors(401, 422)
Filter = Annotated[ResultFilter, Query()]


class CSVResponse(PlainTextResponse):
    media_type = "text/csv"


class LaTeXResponse(PlainTextResponse):
    media_type = "text/x-tex"


def _stats(store: Store, where: ResultFilter) -> stats.Stats:
    return stats.compute(store.list_trials(**where.model_dump(), state="finished"))


@router.get("/stats", dependencies=READ, responses=READ_ERRORS)
def get_stats(store: StoreDep, where: Filter) -> stats.Stats:
    """Per world x algorithm: Table I columns, Wilson interval, SPL, path length; Fisher DQN vs DDQN."""
    return _stats(store, where)


@router.get("/stats/battery", dependencies=READ, responses=READ_ERRORS)
def get_battery_stats(store: StoreDep, where: Filter) -> battery_stats.BatteryStats:
    """Success and episode time against the battery voltage each trial started at: one point per counted trial,
    and per algorithm 0.2 V bins with their success rate (Wilson 95 %) and mean episode time of successes."""
    return battery_stats.compute(store.list_trials(**where.model_dump(), state="finished"))


@router.get("/stats/plan", dependencies=READ, responses=READ_ERRORS)
def get_plan(query: Annotated[PlanQuery, Query()]) -> stats.Plan:
    """How many trials per algorithm a two-sided exact Fisher test needs to tell success rates ``p1`` and ``p2``
    apart with ``power`` (searched up to 300), and the power the paper's 4 trials had (as ``arena study plan``)."""
    return stats.plan(query.p1, query.p2, query.alpha, query.power)


@router.get("/stats/table.csv", response_class=CSVResponse, dependencies=READ, responses=READ_ERRORS)
def stats_csv(store: StoreDep, where: Filter) -> CSVResponse:
    return CSVResponse(table_export.to_csv(_stats(store, where)))


@router.get("/stats/table.html", response_class=HTMLResponse, dependencies=READ, responses=READ_ERRORS)
def stats_html(store: StoreDep, where: Filter) -> HTMLResponse:
    return HTMLResponse(table_export.to_html(_stats(store, where)))


@router.get("/stats/table.tex", response_class=LaTeXResponse, dependencies=READ, responses=READ_ERRORS)
def stats_latex(store: StoreDep, where: Filter) -> LaTeXResponse:
    """A LaTeX ``table`` with a booktabs ``tabular``."""
    return LaTeXResponse(table_export.to_latex(_stats(store, where)))


@router.get("/export/trials.csv", response_class=CSVResponse, dependencies=READ, responses=READ_ERRORS)
def export_trials_csv(store: StoreDep, where: Filter) -> CSVResponse:
    """One row per trial with its session's fields."""
    trials = store.list_trials(**where.model_dump())
    sessions = {s.id: s for s in store.list_sessions(world=where.world)}  # a trial's algorithm may not be its session's
    return CSVResponse(trials_csv(trials, sessions),
                       headers={"Content-Disposition": 'attachment; filename="trials.csv"'})


@router.get("/export/trials.json", dependencies=READ, responses=READ_ERRORS)
def export_trials_json(store: StoreDep, where: Filter) -> Export:
    """Sessions, trials and the event log (trajectories: per trial, ``/api/trials/{id}/export.json``)."""
    trials = store.list_trials(**where.model_dump())
    with_trials = {t.session_id for t in trials}  # a session of several models holds trials of several algorithms
    sessions = [s for s in store.list_sessions(world=where.world) if where.session_id in (None, s.id)
                and (where.algorithm in (None, s.algorithm) or s.id in with_trials)]
    events = [e for s in sessions for e in store.events(session_id=s.id)]
    return Export(generated_at=now(), sessions=sessions, trials=trials, events=events)


@router.get("/events", dependencies=READ, responses=READ_ERRORS)
def list_events(store: StoreDep, query: Annotated[EventQuery, Query()]) -> list[EventOut]:
    """The audit log: who did what, when."""
    return store.events(**query.model_dump())
