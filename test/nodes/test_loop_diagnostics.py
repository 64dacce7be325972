"""loop_diagnostics: the plant's loop health as diagnostic_msgs/DiagnosticArray CDR."""

from __future__ import annotations

import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from hypothesis import given, settings
from hypothesis import strategies as st
from rclpy.serialization import deserialize_message, serialize_message

from tvsmc_ros.core.loop_health import LoopHealth
from tvsmc_ros.nodes.cdr import CdrError
from tvsmc_ros.nodes.loop_diagnostics import (
    ERROR,
    OK,
    STATUS_NAME,
    WARN,
    Status,
    decode_diagnostic_array,
    encode_diagnostic_array,
    loop_status,
)

H = 1_000_000  # 1 ms [ns]
# ROS strings: UTF-8 text (no lone surrogates, which UTF-8 cannot encode) without NUL
text = st.text(st.characters(codec="utf-8", exclude_characters="\x00"), max_size=20)
statuses = st.lists(
    st.builds(
        Status,
        st.integers(0, 3),
        text,
        text,
        text,
        st.lists(st.tuples(text, text), max_size=4).map(tuple),
    ),
    max_size=3,
)


def _rclpy_msg(stamp_ns: int, sts: list[Status]) -> DiagnosticArray:
    msg = DiagnosticArray()
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
    for s in sts:
        d = DiagnosticStatus(
            level=bytes((s.level,)), name=s.name, message=s.message, hardware_id=s.hardware_id
        )
        d.values = [KeyValue(key=k, value=v) for k, v in s.values]
        msg.status.append(d)
    return msg


@settings(max_examples=60, deadline=None)
@given(stamp=st.integers(0, 2**31 * 10**9 - 1), sts=statuses)
def test_rclpy_reads_what_we_write_and_we_read_what_rclpy_writes(
    stamp: int, sts: list[Status]
) -> None:
    """Both ways (the bytes differ only in padding, which rclpy leaves uninitialised)."""
    ours = encode_diagnostic_array(stamp, sts)
    theirs = serialize_message(_rclpy_msg(stamp, sts))
    assert len(ours) == len(theirs)
    assert deserialize_message(ours, DiagnosticArray) == _rclpy_msg(stamp, sts)
    assert decode_diagnostic_array(theirs) == (stamp, sts)
    assert decode_diagnostic_array(ours) == (stamp, sts)


@pytest.mark.parametrize(
    "data",
    [
        b"\x00\x01\x00\x00",  # header only
        encode_diagnostic_array(5, [Status(0, "n", "m", "h", (("k", "v"),))])[:-3],  # truncated
        b"\x00\x01\x00\x00" + b"\x00" * 8 + b"\x01\x00\x00\x00\x00" + b"\x00" * 3 + b"\xff" * 4,
        b"\x00\x00\x00\x00" + b"\x00" * 16,  # big-endian CDR: not what rmw_fastrtps writes
    ],
)
def test_malformed_bytes_are_refused(data: bytes) -> None:
    with pytest.raises(CdrError):
        decode_diagnostic_array(data)


def _health_after(missed: int, trip: bool) -> LoopHealth:
    """1000 periods, one in ten answered late, the rest on time (but for the trip)."""
    health = LoopHealth(H)
    for k in range(1000):
        answered = (k - 1 if k % 10 == 9 else k) * H
        health.on_interval(k * H, fresh=not (trip and 500 <= k < 600), answered_ns=answered)
    if missed:
        health.on_wake(missed * H)
    return health


@pytest.mark.parametrize(
    ("missed", "trip", "level"),
    [(0, False, OK), (5, False, OK), (6, False, WARN), (0, True, ERROR), (20, True, ERROR)],
)
def test_level_of_a_window(missed: int, trip: bool, level: int) -> None:
    """WARN above 0.5 % of the window's periods missed, ERROR on a watchdog trip."""
    status = loop_status(_health_after(missed, trip), 1.0)
    assert (status.name, status.level) == (STATUS_NAME, level)
    assert status.value("window_periods") == "1000"
    assert status.value("window_missed_periods") == str(missed)
    on_time = 810 if trip else 900
    assert status.value("window_on_time_periods") == status.value("on_time_periods") == str(on_time)
    assert status.value("late_commands") == ("90" if trip else "100")
    assert f"{on_time / 10:.2f} % on time" in status.message
    assert status.value("watchdog_trips") == ("1" if trip else "0")
    assert status.value("unactuated_ms") == ("100" if trip else "0")


def test_windows_restart_and_totals_accumulate() -> None:
    health = _health_after(6, False)
    assert loop_status(health, 1.0).level == WARN
    for k in range(1000, 1500):
        health.on_interval(k * H, fresh=True, answered_ns=k * H)
    second = loop_status(health, 0.5)
    assert second.value("window_on_time_periods") == "500"
    assert second.value("on_time_periods") == "1400"
    assert second.level == OK
    assert second.value("window_periods") == "500"
    assert second.value("window_missed_periods") == "0"
    assert second.value("window_worst_late_ms") == "0.000"
    assert second.value("missed_periods") == "6"
    assert second.value("worst_late_ms") == "6.000"
    assert second.value("periods") == "1500"


@pytest.mark.parametrize("bad", ["\ud800", "a\x00b"])
def test_a_string_that_is_no_ros_string_is_refused_by_name(bad: str) -> None:
    """A lone surrogate (UTF-8 cannot encode it) or a NUL: a CdrError that quotes the string."""
    with pytest.raises(CdrError, match="string") as err:
        encode_diagnostic_array(0, [Status(OK, "plant: realtime loop", "", bad, ())])
    assert repr(bad) in str(err.value)
