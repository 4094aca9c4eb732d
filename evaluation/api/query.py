"""Query parameters as pydantic models (``Annotated[Model, Query()]``), one per route that takes any.

A parameter the model does not name is refused with a 422 naming it and the expected ones: a typo such as
``?algoritm=dqn`` would otherwise return unfiltered data without a word. Routes without query parameters
refuse any through :func:`no_query` (``READ_NO_QUERY``, ``WRITE`` in :mod:`evaluation.api.deps`).
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

from fastapi import Query
from pydantic import BaseModel, ConfigDict, Field, model_validator
from pydantic_core import PydanticCustomError

from evaluation.models import Outcome
from evaluation.schemas import MAX_ID, Algorithm, WorldName

UNKNOWN_QUERY = "unknown_query_parameter"  # the error type; the app answers it with its message alone


class QueryModel(BaseModel):
    model_config = ConfigDict(extra="forbid")

    @model_validator(mode="before")
    @classmethod
    def _refuse_unknown(cls, data: Any) -> Any:
        if isinstance(data, dict):
            known = sorted(field.alias or name for name, field in cls.model_fields.items())
            unknown = sorted(set(data) - set(known))
            if unknown:
                raise PydanticCustomError(UNKNOWN_QUERY, "unknown query parameter(s) {unknown}; expected: {expected}",
                                          {"unknown": ", ".join(map(repr, unknown)),
                                           "expected": ", ".join(known) or "none"})
        return data


class NoQuery(QueryModel):
    """No query parameter at all."""


async def no_query(_: Annotated[NoQuery, Query()]) -> None:
    """A route dependency: the route takes no query parameter."""


WorldFilter = Annotated[WorldName | None, Field(description="only this world")]
AlgorithmFilter = Annotated[Algorithm | None, Field(description="only this algorithm (case-insensitive)")]
SessionFilter = Annotated[int | None, Field(ge=1, le=MAX_ID, description="only this session")]
Limit = Annotated[int, Field(ge=1, le=10_000)]
Offset = Annotated[int, Field(ge=0, le=MAX_ID)]


class Page(QueryModel):
    limit: Limit = 1000
    offset: Offset = 0


class SessionQuery(Page):
    world: WorldFilter = None
    algorithm: AlgorithmFilter = None


class TrialQuery(Page):
    session_id: SessionFilter = None
    world: WorldFilter = None
    algorithm: AlgorithmFilter = None
    outcome: Outcome | None = None
    state: Literal["running", "finished"] | None = None


class TrajectoryQuery(QueryModel):
    source: Annotated[str | None, Field(min_length=1, max_length=32, description="only samples of this source")] = None


class FrameQuery(QueryModel):
    t: Annotated[float, Field(allow_inf_nan=False, description="a time (UNIX seconds): the frame captured nearest it")]


class ResultFilter(QueryModel):
    """Which trials statistics and exports cover."""

    world: WorldFilter = None
    algorithm: AlgorithmFilter = None
    session_id: SessionFilter = None


class EventQuery(Page):
    session_id: SessionFilter = None


Rate = Annotated[float, Field(ge=0.0, le=1.0, description="a success rate in [0, 1]")]


class PlanQuery(QueryModel):
    """``/api/stats/plan``: two success rates, the level and the wanted power."""

    p1: Rate
    p2: Rate
    alpha: Annotated[float, Field(gt=0.0, le=0.5, description="two-sided significance level")] = 0.05
    power: Annotated[float, Field(gt=0.0, lt=1.0, description="the power wanted")] = 0.8
