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


@pytest.mark.parametrize("label", ["stamp=1.5", "stamp=1.0000000001", "joint", "stamp=a.000000001",
                                   " stamp=1.000000000"])
def test_parse_refuses_other_labels(label: str) -> None:
    assert parse_stamp_label(label) is None
