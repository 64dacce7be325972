"""Health of a fixed-period realtime loop: overruns and the actuator command watchdog.

Pure bookkeeping (no ROS, no clock reads): the realtime plant feeds it what its loop saw and
logs the events it returns (``tvsmc_ros.nodes.plant``).

Overrun
    The loop woke up so late that one or more whole periods passed without a sample being
    published: it integrates them with the held command and publishes only the newest sample
    (the physics follow the wall clock). Each such wake-up is one overrun; its size is how late
    the loop woke past the deadline of the sample it should have published [ns].
Watchdog trip
    The arm is integrated without a fresh command: the newest held command is older than
    ``command_timeout`` (or was dropped), so the torque is zero. Counted only once a first
    command has been held: before it the controller has not started, which is not a fault.
    The simulated arm falls under gravity while tripped; ``unactuated_ns`` sums that time.
On time
    The interval [t_k, t_k + h] was integrated with the command that answers the sample
    stamped t_k: for that period the realtime loop was the discrete-time loop of the offline
    simulation and of lockstep (the torque computed from x_k, held over the period). An interval
    integrated with a fresh command that answers an earlier sample is *late* (the answer to t_k
    came after the loop needed it, or never: one period or more of extra delay); so is every
    period an overrun caught up, since its sample was never published. The share of on-time
    periods is the realtime loop's achieved control rate (``bench/bench_realtime.py``).
"""

from __future__ import annotations

import threading
from dataclasses import dataclass, field
from enum import Enum

__all__ = ["LoopHealth", "WatchdogEvent"]


class WatchdogEvent(Enum):
    """A change of the command watchdog's state."""

    TRIPPED = "tripped"
    """The torque has just become zero: no command fresher than ``command_timeout``."""
    RESTORED = "restored"
    """A fresh command is applied again after a trip."""


@dataclass
class LoopHealth:
    """Counters of one realtime loop (period ``period_ns`` [ns]).

    Attributes
    ----------
    overruns : int
        Wake-ups that had to catch up at least one whole missed period.
    missed_periods : int
        Periods integrated without their own sample being published, over all overruns.
    worst_late_ns : int
        The latest wake-up past a sample's deadline, among overruns [ns].
    trips : int
        Times the watchdog went from fresh commands to zero torque.
    unactuated_ns : int
        Integrated time under zero torque after the first command, over all trips [ns].
    tripped_at_ns : int or None
        Stamp of the first interval of the current trip [ns], None when not tripped.
    intervals : int
        Control periods integrated so far (published or caught up).
    on_time : int
        Intervals integrated with the command that answers their own sample.
    late_commands : int
        Intervals integrated with a fresh command that answers an earlier sample.
    window_worst_late_ns : int
        The latest overrun wake-up since :meth:`take_window` was last called [ns].
    window_trips : int
        Watchdog trips since :meth:`take_window` was last called.
    """

    period_ns: int
    overruns: int = 0
    missed_periods: int = 0
    worst_late_ns: int = 0
    trips: int = 0
    unactuated_ns: int = 0
    tripped_at_ns: int | None = None
    intervals: int = 0
    on_time: int = 0
    late_commands: int = 0
    window_worst_late_ns: int = 0
    window_trips: int = 0
    _commanded: bool = False
    _window_start: tuple[int, int, int] = (0, 0, 0)  # (intervals, missed, on_time) at its start
    # the window figures are updated by the loop's thread and read and reset by another one
    _lock: threading.Lock = field(default_factory=threading.Lock, repr=False, compare=False)

    def __post_init__(self) -> None:
        if self.period_ns <= 0:
            raise ValueError(f"period_ns must be > 0, got {self.period_ns}")

    def on_wake(self, late_ns: int) -> int:
        """Record a wake-up ``late_ns`` [ns] past the deadline of the next sample.

        Returns the number of whole periods missed (0: on time, nothing recorded).
        """
        missed = max(0, late_ns) // self.period_ns
        if missed:
            with self._lock:  # taken on overruns only: never on an on-time period
                self.overruns += 1
                self.missed_periods += missed
                self.worst_late_ns = max(self.worst_late_ns, late_ns)
                self.window_worst_late_ns = max(self.window_worst_late_ns, late_ns)
        return missed

    def on_interval(
        self, t_ns: int, fresh: bool, answered_ns: int | None = None
    ) -> WatchdogEvent | None:
        """Record that the interval starting at ``t_ns`` [ns] was integrated with a fresh
        command (``fresh``) answering the sample stamped ``answered_ns`` [ns] (None: not
        known, counted neither on time nor late), or with zero torque; returns the
        watchdog's change, if any."""
        self.intervals += 1
        if fresh:
            self._commanded = True
            if answered_ns == t_ns:
                self.on_time += 1
            elif answered_ns is not None:
                self.late_commands += 1
            if self.tripped_at_ns is not None:
                self.tripped_at_ns = None
                return WatchdogEvent.RESTORED
            return None
        if not self._commanded:
            return None  # before the first command: the controller has not started yet
        self.unactuated_ns += self.period_ns
        if self.tripped_at_ns is None:
            with self._lock:
                self.tripped_at_ns = t_ns
                self.trips += 1
                self.window_trips += 1
            return WatchdogEvent.TRIPPED
        return None

    def take_window(self) -> tuple[int, int, int, int, int]:
        """(periods integrated, periods missed, worst overrun [ns], watchdog trips, periods on
        time) since the previous call (or the start), and start a new window.

        Called from another thread than the loop's: the overrun and trip figures are read and
        reset under the lock their updates take, so none is lost between two windows (an
        on-time period counted while this runs falls in the next window).
        """
        with self._lock:
            intervals, missed, on_time = self.intervals, self.missed_periods, self.on_time
            worst, trips = self.window_worst_late_ns, self.window_trips
            self.window_worst_late_ns = 0
            self.window_trips = 0
            start = self._window_start
            self._window_start = (intervals, missed, on_time)
        return intervals - start[0], missed - start[1], worst, trips, on_time - start[2]

    def summary(self) -> str:
        """One line for the log: periods on time, overruns and watchdog trips so far."""
        share = self.on_time / self.intervals if self.intervals else 0.0
        return (
            f"{100 * share:.2f} % of {self.intervals} periods on time, {self.late_commands} "
            f"with a late command; {self.overruns} overruns ({self.missed_periods} periods "
            f"caught up, worst {self.worst_late_ns / 1e6:.1f} ms late), watchdog tripped "
            f"{self.trips} times ({self.unactuated_ns / 1e6:.0f} ms under zero torque)"
        )
