"""JSON has no NaN or infinity: the one helper that makes a value sendable."""

from __future__ import annotations

import math
from typing import Any


def finite(value: Any, as_text: bool = False) -> Any:
    """``value`` with every non-finite float (NaN, +-inf), also inside dicts, lists and tuples (which become
    lists), replaced by None, or by its text (``"nan"``, ``"inf"``) with ``as_text`` (for echoing input back)."""
    if isinstance(value, float):
        return value if math.isfinite(value) else (str(value) if as_text else None)
    if isinstance(value, dict):
        return {k: finite(v, as_text) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [finite(v, as_text) for v in value]
    return value
