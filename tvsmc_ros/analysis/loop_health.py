"""The realtime plant's loop health, read back from a bag's ``/diagnostics``.

A realtime run's bag holds the plant's ``diagnostic_msgs/DiagnosticArray`` reports
(:mod:`tvsmc_ros.nodes.loop_diagnostics`, one a second). :func:`read_loop_health` keeps the
status named ``plant: realtime loop`` of each and returns the run's totals (from the last
report) and how many report windows were OK / WARN / ERROR. Lockstep bags have no such topic
(the plant waits for every command: it cannot overrun).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from tvsmc_ros.bag.reader import Bag
from tvsmc_ros.core.json_numbers import finite_or_none
from tvsmc_ros.nodes.cdr import CdrError
from tvsmc_ros.nodes.loop_diagnostics import (
    ERROR,
    OK,
    STATUS_NAME,
    TOTAL_KEYS,
    WARN,
    Status,
    decode_diagnostic_array,
)

__all__ = ["DIAGNOSTICS_TOPIC", "LoopHealthSummary", "read_loop_health"]

DIAGNOSTICS_TOPIC = "/diagnostics"
_TYPE = "diagnostic_msgs/msg/DiagnosticArray"


@dataclass(frozen=True)
class LoopHealthSummary:
    """The plant loop's health over a realtime run.

    Attributes
    ----------
    reports : int
        Reports read (one per ``diagnostics_period``, 1 s by default).
    ok, warn, error : int
        Report windows of each level (WARN: more than 0.5 % of the periods missed; ERROR: the
        command watchdog tripped, the arm ran under zero torque).
    totals : dict of str to float
        The run's totals from the last report: ``periods``, ``on_time_periods``,
        ``late_commands``, ``overruns``, ``missed_periods``, ``worst_late_ms`` [ms],
        ``watchdog_trips``, ``unactuated_ms`` [ms] (NaN for a key the report lacks: bags of
        older versions have no ``on_time_periods`` nor ``late_commands``).
    unreadable : int
        ``/diagnostics`` messages that could not be decoded (skipped).
    """

    reports: int
    ok: int
    warn: int
    error: int
    totals: dict[str, float]
    unreadable: int = 0

    @property
    def missed_fraction(self) -> float:
        """Share of the periods integrated without their own published sample [-]."""
        periods = self.totals.get("periods", 0.0)
        return self.totals.get("missed_periods", 0.0) / periods if periods else 0.0

    @property
    def on_time_fraction(self) -> float:
        """Share of the periods integrated with the command answering their own sample [-]
        (:mod:`tvsmc_ros.core.loop_health`); NaN when the reports do not count them."""
        periods = self.totals.get("periods", 0.0)
        return self.totals.get("on_time_periods", math.nan) / periods if periods else math.nan

    def to_dict(self) -> dict[str, Any]:
        """JSON-safe dictionary (a NaN, i.e. a figure the reports lack, becomes None)."""
        return {
            "reports": self.reports,
            "levels": {"ok": self.ok, "warn": self.warn, "error": self.error},
            "totals": {key: finite_or_none(value) for key, value in self.totals.items()},
            "missed_fraction": finite_or_none(self.missed_fraction),
            "on_time_fraction": finite_or_none(self.on_time_fraction),
            "unreadable": self.unreadable,
        }


def _number(status: Status, key: str) -> float:
    try:
        return float(status.value(key) or "nan")
    except ValueError:
        return float("nan")


def read_loop_health(bag: Bag, topic: str = DIAGNOSTICS_TOPIC) -> LoopHealthSummary | None:
    """The plant loop's health from ``topic`` of an open bag, or None when the bag has no
    such report (no topic of type DiagnosticArray, or no status of the plant's loop)."""
    info = bag.topics().get(topic)
    if info is None or info.type != _TYPE:
        return None
    levels = {OK: 0, WARN: 0, ERROR: 0}
    last: Status | None = None
    reports = unreadable = 0
    for msg in bag.messages([topic]):
        try:
            _stamp, statuses = decode_diagnostic_array(msg.data)
        except CdrError:
            unreadable += 1
            continue
        for status in statuses:
            if status.name != STATUS_NAME:
                continue
            reports += 1
            levels[status.level if status.level in levels else ERROR] += 1
            last = status
    if last is None:
        return None
    totals = {key: _number(last, key) for key in TOTAL_KEYS}
    return LoopHealthSummary(reports, levels[OK], levels[WARN], levels[ERROR], totals, unreadable)
