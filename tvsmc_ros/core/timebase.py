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


def clock_step_ns(epoch_ns: int, mono0_ns: int, ros_now_ns: int, mono_now_ns: int) -> int:
    """How far the ROS (system) clock has moved against the monotonic clock [ns].

    ``(epoch_ns, mono0_ns)`` is one instant read on both clocks. Both advance at the same rate
    (NTP slewing adjusts both), so the result stays 0 until the system clock is *stepped*
    (``clock_settime``, an NTP step, a resumed virtual machine); it is then the size of the
    step, positive when the system clock jumped ahead.
    """
    return (ros_now_ns - epoch_ns) - (mono_now_ns - mono0_ns)


def grid_shift_ns(step_ns: int, period_ns: int) -> int:
    """The whole number of periods nearest to ``step_ns`` [ns]: 0 while |step| < period / 2.

    A realtime plant adds it to its stamp epoch, so its stamps stay on the grid of multiples
    of ``period_ns`` and within half a period of the system clock after a clock step.
    """
    return ((step_ns + period_ns // 2) // period_ns) * period_ns


#: A pair of clock reads taking longer than this is not used to detect a clock step [ns].
CLOCK_READ_LIMIT_NS = 50_000


def follow_clock_step(
    epoch_ns: int, mono0_ns: int, period_ns: int, before_ns: int, ros_now_ns: int, after_ns: int
) -> int:
    """The stamp epoch [ns] after a possible step of the system clock.

    ``ros_now_ns`` was read between the monotonic reads ``before_ns`` and ``after_ns``; when
    they are more than :data:`CLOCK_READ_LIMIT_NS` apart (the thread was preempted between
    the reads) nothing is concluded and ``epoch_ns`` is returned unchanged. Otherwise the
    epoch moves by :func:`grid_shift_ns` of the measured :func:`clock_step_ns`.
    """
    if after_ns - before_ns > CLOCK_READ_LIMIT_NS:
        return epoch_ns
    step = clock_step_ns(epoch_ns, mono0_ns, ros_now_ns, (before_ns + after_ns) // 2)
    return epoch_ns + grid_shift_ns(step, period_ns)


def state_stamp_verdict(
    t_ns: int,
    last_ns: int | None,
    now_ns: int | None,
    timeout_ns: int,
) -> str:
    """What a controller does with a state stamped ``t_ns`` [ns].

    ``last_ns`` is the stamp of the last answered state (None: none yet); ``now_ns`` the
    node's clock in realtime, None in lockstep (no clock test: stamps are plant time);
    ``timeout_ns`` the realtime staleness limit (``state_timeout``).

    Returns one of
    ``"duplicate"`` (same stamp as the last answered: re-send its command),
    ``"restart"`` (stamp back to 0 below the last: a restarted lockstep plant),
    ``"clock_back"`` (realtime: the last answered stamp is more than ``timeout_ns`` ahead of
    the node clock, so the clock was stepped back; answer and re-arm),
    ``"older"`` (older than the last answered: refuse),
    ``"stale"`` / ``"future"`` (realtime: more than ``timeout_ns`` behind / ahead of the
    node clock: refuse), or ``"ok"``.
    """
    if last_ns is not None and t_ns == last_ns:
        return "duplicate"
    if now_ns is not None:
        if now_ns - t_ns > timeout_ns:
            return "stale"
        if t_ns - now_ns > timeout_ns:
            return "future"
    if last_ns is not None and t_ns < last_ns:
        if t_ns == 0:
            return "restart"
        if now_ns is not None and last_ns - now_ns > timeout_ns:
            return "clock_back"
        return "older"
    return "ok"
