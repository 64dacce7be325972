"""Numbers for strict JSON: NaN and the infinities become null.

JSON (RFC 8259) has no NaN nor infinity, and ``json.dumps(..., allow_nan=False)`` refuses
them. Every report of the package (metrics, loop health, sweeps, ``tvsmc sim --json``) writes
a metric that is undefined -- a settling time never reached, a fraction of no samples -- as
``null``, through these helpers.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import Any

__all__ = ["finite_list", "finite_or_none", "json_safe"]


def finite_or_none(value: float) -> float | None:
    """``float(value)`` when finite, else None."""
    x = float(value)
    return x if math.isfinite(x) else None


def finite_list(values: Iterable[float]) -> list[float | None]:
    """:func:`finite_or_none` of each value."""
    return [finite_or_none(v) for v in values]


def json_safe(value: Any) -> Any:
    """``value`` with every float inside lists, tuples (made lists) and dicts through
    :func:`finite_or_none`; anything else as it is."""
    if isinstance(value, float):
        return finite_or_none(value)
    if isinstance(value, list | tuple):
        return [json_safe(v) for v in value]
    if isinstance(value, dict):
        return {k: json_safe(v) for k, v in value.items()}
    return value
