"""Integer-nanosecond time base shared by the simulator and the nodes."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from tvsmc_ros.core.timebase import (
    NS_PER_S,
    format_stamp_label,
    grid_time_ns,
    join_ns,
    parse_stamp_label,
    seconds,
    split_ns,
    to_ns,
)


def test_seconds_and_to_ns() -> None:
    assert NS_PER_S == 1_000_000_000
    assert seconds(1_500_000_000) == 1.5
    assert to_ns(1e-3) == 1_000_000 and to_ns(1e-4) == 100_000 and to_ns(0.0015) == 1_500_000
    for bad in (math.nan, math.inf):
        with pytest.raises(ValueError, match="finite"):
            to_ns(bad)


def test_grid_is_not_accumulated() -> None:
    # k h computed in integers, then one division: exact grid times, no drift
    h = to_ns(1e-3)
    assert seconds(grid_time_ns(10_000, h)) == 10.0
    acc = 0.0
    for _ in range(10_000):
        acc += 1e-3
    assert acc != 10.0  # what accumulating float time would give


@given(st.integers(0, 10**15))
def test_split_join_and_labels_round_trip(t_ns: int) -> None:
    sec, nsec = split_ns(t_ns)
    assert 0 <= nsec < NS_PER_S and join_ns(sec, nsec) == t_ns
    label = format_stamp_label(t_ns)
    assert label.startswith("stamp=") and len(label.split(".")[1]) == 9
    assert parse_stamp_label(label) == t_ns


@pytest.mark.parametrize(
    "label", ["stamp=1.5", "stamp=1.0000000001", "joint", "stamp=a.000000001", " stamp=1.000000000"]
)
def test_parse_refuses_other_labels(label: str) -> None:
    assert parse_stamp_label(label) is None


def test_clock_step_is_zero_while_both_clocks_run_together() -> None:
    from tvsmc_ros.core.timebase import clock_step_ns

    epoch, mono0 = 1_700_000_000_000_000_000, 5_000_000_000
    assert clock_step_ns(epoch, mono0, epoch + 123_456_789, mono0 + 123_456_789) == 0
    # the system clock stepped 290 ms ahead (a resumed VM) / 40 ms back (an NTP step)
    assert clock_step_ns(epoch, mono0, epoch + 10**9 + 290_000_000, mono0 + 10**9) == 290_000_000
    assert clock_step_ns(epoch, mono0, epoch + 10**9 - 40_000_000, mono0 + 10**9) == -40_000_000


@pytest.mark.parametrize(
    ("step", "shift"),
    [
        (0, 0),
        (499_999, 0),
        (-499_999, 0),
        (500_000, 1_000_000),
        (-500_001, -1_000_000),
        (290_400_000, 290_000_000),
        (-40_600_000, -41_000_000),
    ],
)
def test_grid_shift_is_the_nearest_whole_number_of_periods(step: int, shift: int) -> None:
    from tvsmc_ros.core.timebase import grid_shift_ns

    assert grid_shift_ns(step, 1_000_000) == shift


MS = 1_000_000


@pytest.mark.parametrize(
    ("t", "last", "now", "verdict"),
    [
        (5 * MS, None, None, "ok"),  # lockstep, first state
        (5 * MS, 4 * MS, None, "ok"),
        (4 * MS, 4 * MS, None, "duplicate"),  # a lockstep re-send
        (3 * MS, 4 * MS, None, "older"),
        (0, 4 * MS, None, "restart"),  # a restarted lockstep plant
        (1000 * MS, 999 * MS, 1005 * MS, "ok"),  # realtime, 5 ms old (timeout 20 ms)
        (1000 * MS, 999 * MS, 1021 * MS, "stale"),
        (1000 * MS, 999 * MS, 979 * MS, "future"),
        (1000 * MS, 1000 * MS, 5000 * MS, "duplicate"),  # a duplicate is answered from cache
        (1000 * MS, 1001 * MS, 1002 * MS, "older"),  # realtime, last one not ahead of now
        # realtime: the last answered stamp is 300 ms ahead of the node clock: it went back
        (1000 * MS, 1300 * MS, 1001 * MS, "clock_back"),
    ],
)
def test_state_stamp_verdict(t: int, last: int | None, now: int | None, verdict: str) -> None:
    from tvsmc_ros.core.timebase import state_stamp_verdict

    assert state_stamp_verdict(t, last, now, 20 * MS) == verdict


def test_follow_clock_step_moves_the_epoch_by_whole_periods_unless_the_read_was_slow() -> None:
    from tvsmc_ros.core.timebase import CLOCK_READ_LIMIT_NS, follow_clock_step

    h, epoch, mono0 = MS, 1_700_000_000_000 * MS, 7_000 * MS
    mono = mono0 + 2_000 * MS  # 2 s later on the monotonic clock
    # clocks together (a 10 µs read): unchanged
    together = epoch + 2_000 * MS + 5_000
    assert follow_clock_step(epoch, mono0, h, mono, together, mono + 10_000) == epoch
    # the system clock jumped 290.3 ms ahead: the epoch follows by 290 periods
    ros = epoch + 2_000 * MS + 290_300_000
    assert follow_clock_step(epoch, mono0, h, mono, ros, mono) == epoch + 290 * MS
    # ... unless the reads were interrupted (then the next tick decides)
    assert follow_clock_step(epoch, mono0, h, mono, ros, mono + CLOCK_READ_LIMIT_NS + 1) == epoch
    # 40 ms back
    assert follow_clock_step(epoch, mono0, h, mono, epoch + 1_960 * MS, mono) == epoch - 40 * MS
