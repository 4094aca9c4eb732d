"""Trial data as CSV (one row per trial) and JSON (sessions, trials, events; per trial also samples).

A trial's algorithm, model_id and model_hash are its own: the model that drove it (in a session of one
model, the session's).

A CSV text cell that a spreadsheet would run as a formula (it starts with ``= + - @``, a tab or a carriage
return) is written with a leading ``'``, so opening an export never runs an operator's or attacker's text.
"""

from __future__ import annotations

import csv
import io
from collections.abc import Iterable, Mapping
from datetime import datetime

from pydantic import BaseModel

from evaluation.schemas import EventOut, SampleOut, SessionOut, TrialOut

TRIAL_COLUMNS = [
    "trial_id", "session_id", "session_name", "world", "algorithm", "model_id", "model_hash", "robot_namespace",
    "operator", "goal_index", "goal_x", "goal_y", "repetition", "start_x", "start_y", "start_yaw", "started_at",
    "ended_at", "outcome", "auto_outcome", "override_reason", "episode_time", "path_length", "min_clearance",
    "n_commands", "shortest_path", "paused_time",  # new columns go last: readers index the old ones
]


class Export(BaseModel):
    generated_at: datetime
    sessions: list[SessionOut]
    trials: list[TrialOut]
    events: list[EventOut]


class TrialExport(BaseModel):
    generated_at: datetime
    session: SessionOut
    trial: TrialOut
    samples: list[SampleOut]
    events: list[EventOut]


FORMULA_STARTS = ("=", "+", "-", "@", "\t", "\r")


def inert(value: object) -> object:
    """A CSV cell no spreadsheet runs as a formula: text starting with one of :data:`FORMULA_STARTS` gets a
    leading ``'``; numbers (a negative coordinate too) stay numbers."""
    return "'" + value if isinstance(value, str) and value.startswith(FORMULA_STARTS) else value


def _cell(value: object) -> object:
    if value is None:
        return ""
    if isinstance(value, datetime):
        return value.isoformat()
    return inert(getattr(value, "value", value))  # enums as their value


def trials_csv(trials: Iterable[TrialOut], sessions: Mapping[int, SessionOut]) -> str:
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(TRIAL_COLUMNS)
    for t in trials:
        s = sessions[t.session_id]
        writer.writerow([_cell(v) for v in (
            t.id, t.session_id, s.name, t.world, t.algorithm, t.model_id, t.model_hash, s.robot_namespace, s.operator,
            t.goal_index, t.goal.x, t.goal.y, t.repetition, t.start.x, t.start.y, t.start.yaw, t.started_at,
            t.ended_at, t.outcome, t.auto_outcome, t.override_reason, t.episode_time, t.path_length,
            t.min_clearance, t.n_commands, t.shortest_path, t.paused_time)])
    return out.getvalue()
