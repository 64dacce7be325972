"""LoopHealth: overrun and watchdog bookkeeping of the realtime plant loop."""

from __future__ import annotations

import pytest

from tvsmc_ros.core.loop_health import LoopHealth, WatchdogEvent

H = 1_000_000  # 1 ms period [ns]


def test_on_time_and_sub_period_lateness_are_not_overruns() -> None:
    health = LoopHealth(H)
    assert health.on_wake(-5_000) == 0  # woke early (a sleep that returned before the deadline)
    assert health.on_wake(0) == 0
    assert health.on_wake(H - 1) == 0
    assert (health.overruns, health.missed_periods, health.worst_late_ns) == (0, 0, 0)


def test_overruns_count_whole_missed_periods_and_keep_the_worst() -> None:
    health = LoopHealth(H)
    assert health.on_wake(H) == 1
    assert health.on_wake(330 * H + 400_000) == 330
    assert health.on_wake(2 * H + 1) == 2
    assert health.overruns == 3
    assert health.missed_periods == 333
    assert health.worst_late_ns == 330 * H + 400_000


def test_no_trip_before_the_first_command() -> None:
    health = LoopHealth(H)
    for k in range(100):
        assert health.on_interval(k * H, fresh=False) is None
    assert (health.trips, health.unactuated_ns, health.tripped_at_ns) == (0, 0, None)


def test_a_trip_is_reported_once_and_timed_until_a_fresh_command() -> None:
    health = LoopHealth(H)
    assert health.on_interval(0, fresh=True) is None
    assert health.on_interval(H, fresh=False) is WatchdogEvent.TRIPPED
    assert health.tripped_at_ns == H
    for k in range(2, 50):
        assert health.on_interval(k * H, fresh=False) is None
    assert health.on_interval(50 * H, fresh=True) is WatchdogEvent.RESTORED
    assert health.tripped_at_ns is None
    assert health.on_interval(51 * H, fresh=False) is WatchdogEvent.TRIPPED
    assert health.on_interval(52 * H, fresh=True) is WatchdogEvent.RESTORED
    assert health.trips == 2
    assert health.unactuated_ns == 50 * H  # 49 intervals in the first trip, 1 in the second


def test_on_time_only_when_the_command_answers_the_intervals_own_sample() -> None:
    """On time: the held command answers the sample that starts the interval. A fresh
    command for an earlier sample is late; zero torque and unknown stamps are neither."""
    health = LoopHealth(H)
    health.on_interval(0, fresh=True, answered_ns=0)  # on time
    health.on_interval(H, fresh=True, answered_ns=0)  # the answer to t=H was not there yet
    health.on_interval(2 * H, fresh=True, answered_ns=2 * H)  # on time
    health.on_interval(3 * H, fresh=True, answered_ns=H)  # two periods behind: late
    health.on_interval(4 * H, fresh=False, answered_ns=0)  # zero torque: not late, tripped
    health.on_interval(5 * H, fresh=True)  # stamp unknown: counted neither way
    assert (health.intervals, health.on_time, health.late_commands) == (6, 2, 2)
    assert health.take_window()[4] == 2
    health.on_interval(6 * H, fresh=True, answered_ns=6 * H)
    assert health.take_window() == (1, 0, 0, 0, 1)  # a new window counts from its start


def test_summary_names_both_counts() -> None:
    health = LoopHealth(H)
    health.on_wake(12 * H + 300_000)
    health.on_interval(0, True, 0)
    health.on_interval(H, False)
    assert health.summary() == (
        "50.00 % of 2 periods on time, 0 with a late command; "
        "1 overruns (12 periods caught up, worst 12.3 ms late), "
        "watchdog tripped 1 times (1 ms under zero torque)"
    )


@pytest.mark.parametrize("period_ns", [0, -H])
def test_a_period_must_be_positive(period_ns: int) -> None:
    with pytest.raises(ValueError, match="period_ns"):
        LoopHealth(period_ns)


def test_no_overrun_is_lost_between_windows_read_from_another_thread() -> None:
    """The loop's thread records while another takes windows: the windows add up."""
    import sys
    import threading

    health = LoopHealth(H)
    windows: list[tuple[int, int, int, int]] = []
    done = threading.Event()

    def reporter() -> None:
        while not done.is_set():
            windows.append(health.take_window())

    switch = sys.getswitchinterval()
    sys.setswitchinterval(1e-6)  # switch threads as often as CPython can: the race shows
    try:
        thread = threading.Thread(target=reporter)
        thread.start()
        for k in range(20_000):
            health.on_wake(2 * H if k % 3 == 0 else 0)
            health.on_interval(k * H, fresh=True)
        done.set()
        thread.join()
    finally:
        sys.setswitchinterval(switch)
    windows.append(health.take_window())
    assert sum(w[1] for w in windows) == health.missed_periods == 2 * 6667
    assert sum(w[0] for w in windows) == health.intervals == 20_000
    # a window that holds missed periods holds their lateness too (the race a lock prevents)
    assert all(w[2] == 2 * H for w in windows if w[1] > 0)
    assert all(w[2] == 0 for w in windows if w[1] == 0)
    assert max(w[2] for w in windows) == 2 * H
