"""The realtime plant's /diagnostics read back from bags (tvsmc_ros.analysis.loop_health)."""

from __future__ import annotations

import io
import json
import math
from pathlib import Path

import pytest
from bag_factory import TS, _header, experiment_messages, make_experiment, write_rosbags_bag
from rich.console import Console

from tvsmc_ros.analysis.loop_health import read_loop_health
from tvsmc_ros.analysis.report import analyze_bag, render_table, reports_to_json
from tvsmc_ros.bag.reader import open_bag
from tvsmc_ros.nodes.loop_diagnostics import ERROR, OK, STATUS_NAME, WARN

DA = "diagnostic_msgs/msg/DiagnosticArray"


def _report(t_ns: int, level: int, totals: dict[str, str], name: str = STATUS_NAME):
    """A DiagnosticArray built with rosbags' types (an independent writer)."""
    kv = TS.types["diagnostic_msgs/msg/KeyValue"]
    status = TS.types["diagnostic_msgs/msg/DiagnosticStatus"](
        level=level,
        name=name,
        message="m",
        hardware_id="h",
        values=[kv(key=k, value=v) for k, v in totals.items()],
    )
    return TS.types[DA](header=_header(t_ns), status=[status])


TOTALS = [
    {"periods": "1000", "overruns": "2", "missed_periods": "3", "worst_late_ms": "2.500",
     "watchdog_trips": "0", "unactuated_ms": "0"},
    {"periods": "2000", "overruns": "9", "missed_periods": "20", "worst_late_ms": "4.000",
     "watchdog_trips": "0", "unactuated_ms": "0"},
    {"periods": "3000", "on_time_periods": "2550", "late_commands": "60", "overruns": "10",
     "missed_periods": "350", "worst_late_ms": "330.100", "watchdog_trips": "1",
     "unactuated_ms": "280"},
]  # fmt: skip


@pytest.fixture(scope="module")
def exp():
    return make_experiment(n=2, steps=400, t0_ns=3_000_000_000)


def _bag(path: Path, exp, extra: list) -> Path:
    msgs = sorted(experiment_messages(exp) + extra, key=lambda m: m[2])
    return write_rosbags_bag(path, msgs)


def test_totals_from_the_last_report_and_levels_counted(exp, tmp_path: Path) -> None:
    t = exp.t_ns.tolist()
    extra = [
        ("/diagnostics", DA, t[100] + 7, _report(t[100], OK, TOTALS[0])),
        ("/diagnostics", DA, t[200] + 7, _report(t[200], WARN, TOTALS[1])),
        ("/diagnostics", DA, t[250] + 7, _report(t[250], OK, {}, name="another node")),
        ("/diagnostics", DA, t[300] + 7, _report(t[300], ERROR, TOTALS[2])),
    ]
    r = analyze_bag(_bag(tmp_path / "rt", exp, extra))
    h = r.plant_loop
    assert h is not None
    assert (h.reports, h.ok, h.warn, h.error, h.unreadable) == (3, 1, 1, 1, 0)
    assert h.totals == {
        "periods": 3000.0, "on_time_periods": 2550.0, "late_commands": 60.0, "overruns": 10.0,
        "missed_periods": 350.0, "worst_late_ms": 330.1, "watchdog_trips": 1.0,
        "unactuated_ms": 280.0,
    }  # fmt: skip
    assert h.missed_fraction == pytest.approx(350 / 3000)
    assert h.on_time_fraction == pytest.approx(2550 / 3000)
    doc = json.loads(json.dumps(reports_to_json([r]), allow_nan=False))
    assert doc["bags"][0]["plant_loop"]["levels"] == {"ok": 1, "warn": 1, "error": 1}
    assert doc["bags"][0]["plant_loop"]["on_time_fraction"] == pytest.approx(0.85)
    out = io.StringIO()
    render_table([r], Console(file=out, width=250))
    line = next(ln for ln in out.getvalue().splitlines() if "plant loop" in ln)
    assert "3000 periods, 85.00 % on time, 11.67 % missed" in line and "1 ERROR" in line, line


def test_a_report_without_on_time_counts_reads_as_unknown(exp, tmp_path: Path) -> None:
    """Bags of versions before the on-time counts: NaN in the totals, None in the JSON (which
    stays strict JSON), and no on-time figure in the table."""
    t = exp.t_ns.tolist()
    extra = [("/diagnostics", DA, t[300] + 7, _report(t[300], OK, TOTALS[1]))]
    r = analyze_bag(_bag(tmp_path / "old", exp, extra))
    h = r.plant_loop
    assert h is not None
    assert math.isnan(h.totals["on_time_periods"]) and math.isnan(h.on_time_fraction)
    doc = json.loads(json.dumps(reports_to_json([r]), allow_nan=False))
    loop = doc["bags"][0]["plant_loop"]
    assert loop["on_time_fraction"] is None and loop["totals"]["late_commands"] is None
    assert loop["totals"]["periods"] == 2000.0
    out = io.StringIO()
    render_table([r], Console(file=out, width=250))
    line = next(ln for ln in out.getvalue().splitlines() if "plant loop" in ln)
    assert "2000 periods, 1.00 % missed" in line and "on time" not in line, line


def test_a_lockstep_bag_has_no_loop_health(exp, tmp_path: Path) -> None:
    r = analyze_bag(_bag(tmp_path / "ls", exp, []))
    assert r.plant_loop is None
    assert reports_to_json([r])["bags"][0]["plant_loop"] is None


def test_unreadable_reports_are_skipped_and_counted(exp, tmp_path: Path) -> None:
    t = exp.t_ns.tolist()
    extra = [
        ("/diagnostics", DA, t[10], _report(t[10], OK, TOTALS[0])),
        ("/diagnostics", DA, t[20], b"\x00\x01\x00\x00\xff\xff"),  # not a DiagnosticArray
    ]
    with open_bag(_bag(tmp_path / "bad", exp, extra)) as bag:
        h = read_loop_health(bag)
    assert h is not None and (h.reports, h.unreadable) == (1, 1)
    assert h.totals["periods"] == 1000.0
