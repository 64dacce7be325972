"""Integer-nanosecond time grid shared by the offline simulator and the ROS nodes.

Both sides compute every float time as ``t_ns / 1e9`` from an integer nanosecond count, so the
same sample instant is the same float everywhere (no accumulated float time).
"""

from __future__ import annotations

import math
import re

NS_PER_S = 1_000_000_000
_STAMP_RE = re.compile(r"^stamp=(-?\d+)\.(\d{9})$")


def seconds(t_ns: int) -> float:
    """Float seconds of an integer nanosecond time stamp [s]."""
    return t_ns / 1e9


def to_ns(t_s: float) -> int:
    """Nearest integer nanoseconds of a float time [s]; refuses NaN and inf."""
    if not math.isfinite(t_s):
        raise ValueError(f"time must be finite, got {t_s!r}")
    return int(round(t_s * NS_PER_S))


def grid_time_ns(k: int, period_ns: int) -> int:
    """Time of grid sample ``k`` of a period ``period_ns`` [ns]."""
    return k * period_ns


def split_ns(t_ns: int) -> tuple[int, int]:
    """(sec, nanosec) of a non-negative ns time, as builtin_interfaces/Time holds it."""
    return t_ns // NS_PER_S, t_ns % NS_PER_S


def join_ns(sec: int, nanosec: int) -> int:
    """ns time of a (sec, nanosec) pair."""
    return sec * NS_PER_S + nanosec


def format_stamp_label(t_ns: int) -> str:
    """The ``stamp=<sec>.<nanosec>`` label carried by command and diagnostics layouts."""
    sec, nsec = split_ns(t_ns)
    return f"stamp={sec}.{nsec:09d}"


def parse_stamp_label(label: str) -> int | None:
    """ns time of a ``stamp=<sec>.<nanosec>`` label, or None when the label is not one."""
    m = _STAMP_RE.match(label)
    if m is None:
        return None
    return join_ns(int(m.group(1)), int(m.group(2)))
