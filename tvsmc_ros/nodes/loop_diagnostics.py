"""The realtime plant's loop health as a standard ``diagnostic_msgs/DiagnosticArray``.

The plant publishes one :class:`Status` on ``/diagnostics`` (the topic the ROS diagnostics
aggregator and rqt_robot_monitor read) every ``diagnostics_period`` in realtime mode, so
the bag of a realtime run says whether the simulated arm kept its deadlines and got its
commands; ``tvsmc analyze`` reports the last one. (The controller's per-step numbers are a
different topic, ``/tvsmc/diagnostics``.)

Level of a report window (:func:`loop_status`):

* ERROR: the command watchdog tripped (the arm ran under zero torque) in the window, or is
  tripped now;
* WARN: more than :data:`MISSED_WARN_FRACTION` of the window's periods were missed (integrated
  without their own published sample; issue 3's rate target is 0.5 %);
* OK otherwise.

The CDR codec is written here (``nodes.cdr`` primitives), without rclpy, so that analysis
decodes bags with no ROS message package imported; test/nodes/test_loop_diagnostics.py checks
it against rclpy's ``serialize_message``.
"""

from __future__ import annotations

from dataclasses import dataclass

from tvsmc_ros.core.loop_health import LoopHealth
from tvsmc_ros.nodes.cdr import CdrError, Reader, Writer

__all__ = [
    "ERROR",
    "MISSED_WARN_FRACTION",
    "OK",
    "STATUS_NAME",
    "TOTAL_KEYS",
    "WARN",
    "Status",
    "decode_diagnostic_array",
    "encode_diagnostic_array",
    "loop_status",
]

OK, WARN, ERROR = 0, 1, 2  # diagnostic_msgs/DiagnosticStatus levels
STATUS_NAME = "plant: realtime loop"
HARDWARE_ID = "tvsmc_ros simulated 2-link arm"
TOTAL_KEYS = (
    "periods",
    "on_time_periods",
    "late_commands",
    "overruns",
    "missed_periods",
    "worst_late_ms",
    "watchdog_trips",
    "unactuated_ms",
)
"""Keys of the run's totals in every status (the rest are the window's and the settings)."""
MISSED_WARN_FRACTION = 0.005
"""Share of a window's periods missed above which the window is WARN (issue 3: 0.5 %)."""


@dataclass(frozen=True)
class Status:
    """One ``diagnostic_msgs/DiagnosticStatus``: level, name, message, hardware_id, values
    (key, value strings, in order)."""

    level: int
    name: str
    message: str
    hardware_id: str
    values: tuple[tuple[str, str], ...]

    def value(self, key: str) -> str | None:
        """The value of ``key``, or None."""
        return next((v for k, v in self.values if k == key), None)


def loop_status(health: LoopHealth, window_s: float) -> Status:
    """The status of the window since the previous call (:meth:`LoopHealth.take_window`),
    with the run's totals; ``window_s`` is the window's wall length [s]."""
    periods, missed, worst_ns, trips, on_time = health.take_window()
    tripped = health.tripped_at_ns is not None
    share = missed / periods if periods else 0.0
    if trips or tripped:
        level = ERROR
        watchdog = "tripped now" if tripped else f"tripped {trips} times"
    else:
        level = WARN if share > MISSED_WARN_FRACTION else OK
        watchdog = "ok"
    hz = 1e9 / health.period_ns
    on_share = on_time / periods if periods else 0.0
    message = (
        f"{hz:g} Hz loop: {100 * share:.2f} % of the periods missed in the last "
        f"{window_s:.1f} s (worst wake-up {worst_ns / 1e6:.1f} ms late), "
        f"{100 * on_share:.2f} % on time; watchdog {watchdog}"
    )
    values = (
        ("period_ms", f"{health.period_ns / 1e6:g}"),
        ("window_s", f"{window_s:.3f}"),
        ("window_periods", str(periods)),
        ("window_missed_periods", str(missed)),
        ("window_on_time_periods", str(on_time)),
        ("window_worst_late_ms", f"{worst_ns / 1e6:.3f}"),
        ("window_watchdog_trips", str(trips)),
        ("periods", str(health.intervals)),
        ("on_time_periods", str(health.on_time)),
        ("late_commands", str(health.late_commands)),
        ("overruns", str(health.overruns)),
        ("missed_periods", str(health.missed_periods)),
        ("worst_late_ms", f"{health.worst_late_ns / 1e6:.3f}"),
        ("watchdog_trips", str(health.trips)),
        ("unactuated_ms", f"{health.unactuated_ns / 1e6:.0f}"),
        ("watchdog_tripped", "true" if tripped else "false"),
    )
    return Status(level, STATUS_NAME, message, HARDWARE_ID, values)


def encode_diagnostic_array(stamp_ns: int, statuses: tuple[Status, ...] | list[Status]) -> bytes:
    """CDR bytes of a ``diagnostic_msgs/DiagnosticArray`` (header frame_id empty)."""
    w = Writer()
    w.time(stamp_ns // 1_000_000_000, stamp_ns % 1_000_000_000)
    w.string("")
    w.u32(len(statuses))
    for st in statuses:
        w.u8(st.level)
        w.string(st.name)
        w.string(st.message)
        w.string(st.hardware_id)
        w.u32(len(st.values))
        for key, value in st.values:
            w.string(key)
            w.string(value)
    return w.bytes()


def _count(r: Reader, min_size: int) -> int:
    """A sequence length, refused when its elements could not fit in what is left."""
    n = r.u32()
    if n * min_size > len(r.data) - r.pos:
        raise CdrError(f"sequence of {n} elements is longer than the message")
    return n


def decode_diagnostic_array(data: bytes) -> tuple[int, list[Status]]:
    """(stamp [ns], statuses) of ``diagnostic_msgs/DiagnosticArray`` CDR bytes.

    Raises
    ------
    CdrError
        On bytes that are not such a message (truncated, impossible lengths, bad UTF-8).
    """
    r = Reader(data)
    try:
        sec, nsec = r.time()
        r.string()  # frame_id
        statuses = []
        for _ in range(_count(r, 17)):  # level + 3 empty strings (4 B each) + a count
            level = r.u8()
            name, message, hardware_id = r.string(), r.string(), r.string()
            values = tuple((r.string(), r.string()) for _ in range(_count(r, 8)))
            statuses.append(Status(level, name, message, hardware_id, values))
    except UnicodeDecodeError as exc:
        raise CdrError(f"a string is not UTF-8: {exc}") from exc
    return sec * 1_000_000_000 + nsec, statuses
