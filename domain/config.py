"""The base of every configuration model (pydantic): frozen, no unknown fields, no NaN or infinity, and
validation declared on the fields (``Field(gt=...)``, ``Literal``) or in a ``model_validator`` where it
spans fields.

A bad value raises :class:`pydantic.ValidationError` (a ``ValueError``); :func:`error_line` turns it into
the one line ``arena`` prints.
"""

from __future__ import annotations

from typing import Self

from pydantic import BaseModel, ConfigDict, ValidationError


class FrozenConfig(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)

    def replace(self, **changes) -> Self:
        """A copy with ``changes``, validated like a new one (``model_copy`` would not validate)."""
        return self.model_validate({**dict(self), **changes})


def error_line(exc: ValidationError) -> str:
    """``TrainConfig: episodes: Input should be greater than or equal to 1 (got 0)``, one clause per error."""
    parts = []
    for err in exc.errors():
        where = ".".join(str(p) for p in err["loc"])
        message = err["msg"].removeprefix("Value error, ")
        got = "" if err["type"] in ("value_error", "missing") else f" (got {err['input']!r})"
        parts.append(f"{where}: {message}{got}" if where else f"{message}{got}")
    return f"{exc.title}: " + "; ".join(parts)
