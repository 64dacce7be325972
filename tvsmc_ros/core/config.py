"""Validation helpers: every configuration error names the field, the value and the rule."""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence


class ConfigError(ValueError):
    """A configuration value broke a rule.

    Attributes
    ----------
    field : str
        Name of the offending field (as the user spells it: dataclass field or ROS parameter).
    value : object
        The refused value.
    rule : str
        The rule it broke, in words.
    """

    def __init__(self, field: str, value: object, rule: str) -> None:
        self.field = field
        self.value = value
        self.rule = rule
        super().__init__(f"{field}={value!r} refused: {rule}")


def finite(field: str, value: float) -> float:
    """Return ``float(value)`` or raise when it is not a finite real number."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(field, value, "must be a real number")
    v = float(value)
    if not math.isfinite(v):
        raise ConfigError(field, value, "must be finite (no NaN or inf)")
    return v


def positive(field: str, value: float) -> float:
    """A finite value > 0."""
    v = finite(field, value)
    if v <= 0.0:
        raise ConfigError(field, value, "must be > 0")
    return v


def cap(field: str, value: float) -> float:
    """An upper limit: a number > 0, ``inf`` for none (an estimate's cap d̂max, b̂max, Âmax,
    the plant's actuator clip ``effort_limit``)."""
    if (
        isinstance(value, bool)
        or not isinstance(value, (int, float))
        or math.isnan(value)
        or value <= 0
    ):
        raise ConfigError(field, value, "must be a number > 0 (inf for none)")
    return float(value)


def non_negative(field: str, value: float) -> float:
    """A finite value >= 0."""
    v = finite(field, value)
    if v < 0.0:
        raise ConfigError(field, value, "must be >= 0")
    return v


def integer_in(field: str, value: object, lo: int, hi: int) -> int:
    """An integer in ``lo..hi`` (bool refused)."""
    if isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= hi:
        raise ConfigError(field, value, f"must be an integer in {lo}..{hi}")
    return value


def in_open_interval(field: str, value: float, lo: float, hi: float) -> float:
    """A finite value in (lo, hi)."""
    v = finite(field, value)
    if not lo < v < hi:
        raise ConfigError(field, value, f"must lie in the open interval ({lo:g}, {hi:g})")
    return v


def in_half_open(field: str, value: float, lo: float, hi: float) -> float:
    """A finite value in (lo, hi]."""
    v = finite(field, value)
    if not lo < v <= hi:
        raise ConfigError(field, value, f"must lie in ({lo:g}, {hi:g}]")
    return v


def one_of(field: str, value: object, choices: Iterable[str]) -> str:
    """A string among ``choices``."""
    options = tuple(choices)
    if not isinstance(value, str) or value not in options:
        raise ConfigError(field, value, f"must be one of {', '.join(options)}")
    return value


def vector(
    field: str,
    value: float | Sequence[float],
    *,
    length: int | None = None,
    allowed_lengths: tuple[int, ...] | None = None,
    minimum: float | None = None,
    strict: bool = False,
) -> tuple[float, ...]:
    """A tuple of finite floats (a scalar becomes a 1-tuple), with optional length and bound."""
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        items: list[object] = [value]
    elif isinstance(value, (str, bytes)) or not isinstance(value, Iterable):
        raise ConfigError(field, value, "must be a number or a list of numbers")
    else:
        items = list(value)
    if not items:
        raise ConfigError(field, value, "must not be empty")
    out = tuple(finite(f"{field}[{i}]", v) for i, v in enumerate(items))  # type: ignore[arg-type]
    if length is not None and len(out) != length:
        raise ConfigError(field, value, f"must have {length} entries")
    if allowed_lengths is not None and len(out) not in allowed_lengths:
        counts = " or ".join(map(str, allowed_lengths))
        raise ConfigError(field, value, f"must have {counts} entries")
    if minimum is not None:
        for i, v in enumerate(out):
            if (strict and v <= minimum) or (not strict and v < minimum):
                op = ">" if strict else ">="
                raise ConfigError(f"{field}[{i}]", v, f"must be {op} {minimum:g}")
    return out


def ros_string_fault(text: str) -> str | None:
    """Why ``text`` is no ROS string (UTF-8 text without NUL, which would end it on the wire),
    or None when it is one. The one rule for the CDR writer and for names given as
    parameters (:func:`ros_names`)."""
    if "\x00" in text:
        return "holds a NUL character, which ends a ROS string"
    if text.isascii():  # O(1) in CPython: the common case needs no trial encoding
        return None
    try:
        text.encode("utf-8")
    except UnicodeEncodeError as exc:
        return f"is not valid UTF-8 text ({exc.object[exc.start : exc.end]!r})"
    return None


def ros_names(field: str, value: Sequence[str]) -> list[str]:
    """Names for message fields (joint names): distinct, non-empty ROS strings
    (:func:`ros_string_fault`)."""
    names = list(value)
    for i, name in enumerate(names):
        if not isinstance(name, str) or not name:
            raise ConfigError(f"{field}[{i}]", name, "must be a non-empty string")
        fault = ros_string_fault(name)
        if fault is not None:
            raise ConfigError(f"{field}[{i}]", name, f"must be a ROS string: it {fault}")
    seen: set[str] = set()
    for i, name in enumerate(names):
        if name in seen:
            raise ConfigError(f"{field}[{i}]", name, "must differ from the other names")
        seen.add(name)
    return names
