"""Metrics of recorded bags, side by side like the paper's Table 1 (rich table or JSON).

Per bag: :func:`tvsmc_ros.core.metrics.compute_metrics` on the aligned series (samples where
``e1`` or ``tau`` is NaN -- e.g. before the first reference window -- are left out), plus the
final adaptive estimates. ``tf`` and ``tau_max`` come from the diagnostics when recorded, else
from the defaults given (the paper's 1 s and 50 N m). Windows are given in manoeuvre time
``t - t0`` [s] and stated in every output.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from rich.console import Console
from rich.table import Table

from tvsmc_ros.analysis.loop_health import LoopHealthSummary, read_loop_health
from tvsmc_ros.analysis.series import Series, TopicNames, load_series
from tvsmc_ros.bag.memory import no_hugepage_advice
from tvsmc_ros.bag.reader import open_bag
from tvsmc_ros.core.json_numbers import finite_list
from tvsmc_ros.core.metrics import Metrics, MetricsError, compute_metrics

__all__ = ["BagReport", "analyze_bag", "missing_samples", "render_table", "reports_to_json"]

PAPER_TF = 1.0
"""Paper's manoeuvre time tf [s] (used when a bag has no diagnostics)."""
PAPER_TAU_MAX = 50.0
"""Paper's actuator limit [N m] (used when a bag has no diagnostics)."""
ISV_NOTE = (
    "ISV is ∫τ² dt in SI units [N² m² s]; the paper's Table 1 values (0.1-0.5) cannot be this "
    "quantity (see NOTES.md), so compare controllers with each other, not with the paper."
)


@dataclass(frozen=True)
class BagReport:
    """Analysis of one bag.

    Attributes
    ----------
    label : str
        Column name (controller or user label).
    series : Series
        The aligned series.
    metrics : Metrics
        Metrics over the window.
    window_manoeuvre : tuple of float
        The window in manoeuvre time ``t - t0`` [s].
    estimates : dict of str to tuple of float
        Final adaptive estimates per joint.
    dropped : int
        Samples left out because ``e1`` or ``tau`` was NaN.
    missing : int
        Samples absent from the record's own grid (:func:`missing_samples`): a gap in the
        recording, which the integrals bridge with one long step.
    largest_gap_s : float
        Longest step between two consecutive samples [s].
    plant_loop : LoopHealthSummary or None
        The realtime plant's loop health from the bag's ``/diagnostics``
        (:mod:`tvsmc_ros.analysis.loop_health`); None without such reports (lockstep).
    """

    label: str
    series: Series
    metrics: Metrics
    window_manoeuvre: tuple[float, float]
    estimates: dict[str, tuple[float, ...]]
    dropped: int
    missing: int = 0
    largest_gap_s: float = 0.0
    plant_loop: LoopHealthSummary | None = None

    def to_dict(self) -> dict[str, Any]:
        """JSON-safe dictionary."""
        s = self.series
        return {
            "label": self.label,
            "bag": s.source,
            "controller": s.controller,
            "labels": dict(s.labels),
            "joints": list(s.joints),
            "tau_source": s.tau_source,
            "window_manoeuvre_s": list(self.window_manoeuvre),
            "dropped_samples": self.dropped,
            "missing_samples": self.missing,
            "largest_gap_s": self.largest_gap_s,
            "plant_loop": None if self.plant_loop is None else self.plant_loop.to_dict(),
            "metrics": self.metrics.to_dict(),
            "estimates": {k: finite_list(v) for k, v in self.estimates.items()},
        }


def missing_samples(t_ns: NDArray[np.int64]) -> tuple[int, float]:
    """Samples missing from the grid of sample stamps ``t_ns`` [ns], and the longest step [s].

    The grid period is the median of the positive steps (a recording at the control period h
    has h almost everywhere); a step dt > 1.5 h misses ``round(dt / h) - 1`` samples. Repeated
    stamps are not steps. (0, 0.0) with fewer than two distinct stamps.
    """
    t = np.asarray(t_ns, dtype=np.int64)
    if t.size > 1 and not bool(np.all(t[1:] >= t[:-1])):
        t = np.sort(t)  # the loaders return sorted stamps; anything else is sorted here
    steps = np.diff(t)
    # The positive steps of the sorted stamps are the steps between distinct stamps (what
    # np.unique then np.diff gives, without numpy 2's hash-based unique: 3.5 s on 3.6 M
    # stamps, against 10 ms for this check and selection).
    steps = steps[steps > 0]
    if steps.size == 0:
        return 0, 0.0
    h = float(np.median(steps))  # > 0: positive steps only
    long = steps[steps > 1.5 * h]
    missing = int(np.sum(np.rint(long / h).astype(np.int64) - 1))
    return missing, float(steps.max()) / 1e9


def _finite_rows(*blocks: NDArray[np.float64]) -> NDArray[np.bool_]:
    """Rows where every value of the (N, n) ``blocks`` is finite (one 1-D test per column:
    numpy's reduction along a short last axis costs several times as much)."""
    ok = np.ones(blocks[0].shape[0], dtype=bool)
    for b in blocks:
        for j in range(b.shape[1]):
            ok &= np.isfinite(b[:, j])
    return ok


def analyze_bag(
    path: str | Path,
    *,
    label: str | None = None,
    window: tuple[float, float] | None = None,
    topics: TopicNames | None = None,
    tf: float = PAPER_TF,
    tau_max: float = PAPER_TAU_MAX,
    thresholds: Sequence[float] = (1e-2, 1e-3),
) -> BagReport:
    """Load a bag and compute its metrics.

    Parameters
    ----------
    path : str or Path
        Bag directory or ``.mcap`` file.
    label : str, optional
        Column label; default the controller mode, else the bag name.
    window : (float, float), optional
        Window in manoeuvre time ``t - t0`` [s]; default the whole record.
    topics : TopicNames, optional
        Topic names.
    tf, tau_max : float
        Manoeuvre time [s] and torque limit [N m] used when the bag has no diagnostics.
    thresholds : sequence of float
        Settling thresholds [rad].

    Returns
    -------
    BagReport

    Raises
    ------
    tvsmc_ros.bag.reader.BagError
        On an unreadable bag.
    MetricsError
        When fewer than two usable samples remain or the window is outside the data.

    Notes
    -----
    Runs without numpy's huge-page advice (:mod:`tvsmc_ros.bag.memory`), like the reader.
    """
    with no_hugepage_advice():
        return _analyze_bag(path, label, window, topics, tf, tau_max, thresholds)


def _analyze_bag(
    path: str | Path,
    label: str | None,
    window: tuple[float, float] | None,
    topics: TopicNames | None,
    tf: float,
    tau_max: float,
    thresholds: Sequence[float],
) -> BagReport:
    with open_bag(path) as bag:  # one open for the series and the loop health
        s = load_series(bag, topics)
        loop = read_loop_health(bag)
    ok = _finite_rows(s.e1, s.tau)
    n_ok = int(np.count_nonzero(ok))
    if n_ok < 2:
        raise MetricsError(f"{s.source}: fewer than 2 samples with finite e1 and torque")
    t0 = s.t0
    abs_window = None if window is None else (t0 + window[0], t0 + window[1])
    sat = s.fields.get("saturated")

    def usable(a: NDArray[np.float64]) -> NDArray[np.float64]:
        # The rows with finite e1 and torque; no selection (and no copy) when every row is
        # usable: compute_metrics sums each joint's column on its own, so the memory order
        # of its inputs changes no value.
        return a if n_ok == ok.size else a[ok]

    m = compute_metrics(
        usable(s.t),
        usable(s.e1),
        usable(s.tau),
        tf=s.scalar("tf") or tf,
        tau_max=s.scalar("tau_max") or tau_max,
        t0=t0,
        window=abs_window,
        saturated=None if sat is None else usable(sat),
        thresholds=thresholds,
    )
    name = label or s.controller or Path(str(path)).name
    wm = (m.window[0] - t0, m.window[1] - t0)
    missing, gap = missing_samples(s.t_ns)
    return BagReport(name, s, m, wm, s.estimates(), ok.size - n_ok, missing, gap, loop)


def reports_to_json(reports: Sequence[BagReport]) -> dict[str, Any]:
    """Machine-readable form of several reports."""
    return {"note": ISV_NOTE, "bags": [r.to_dict() for r in reports]}


def _fmt(x: float) -> str:
    if not math.isfinite(x):
        return "—"
    if x == 0.0:
        return "0"
    if abs(x) >= 1e4 or abs(x) < 1e-3:
        return f"{x:.3e}"
    return f"{x:.4g}"


def _metric_rows(r: BagReport) -> list[tuple[str, str, list[float]]]:
    m = r.metrics
    rows: list[tuple[str, str, list[float]]] = [
        ("IAE ∫|e1|dt", "rad s", list(m.iae)),
        ("ISV ∫τ²dt", "N² m² s", list(m.isv)),
    ]
    for thr, vals in m.settle_time.items():
        rows.append((f"settle |e1|<{thr:g}", "s", list(vals)))
    rows += [
        ("|e1| at t0+tf", "rad", list(m.e1_at_tf)),
        ("max |e1| after tf", "rad", list(m.max_e1_after_tf)),
        ("peak |τ|", "N m", list(m.peak_tau)),
        ("saturated fraction", "-", list(m.saturated_fraction)),
        ("chattering Σ|Δτ|/T", "N m/s", list(m.chattering_index)),
    ]
    for k, v in r.estimates.items():
        rows.append((f"final {k}", "", list(v)))
    return rows


def _loop_line(label: str, h: LoopHealthSummary) -> str:
    """One line on the realtime plant's loop health (yellow when a window was not OK)."""
    t = h.totals
    on_time = h.on_time_fraction
    text = (
        f"{label}: plant loop {t['periods']:.0f} periods, "
        + ("" if math.isnan(on_time) else f"{100 * on_time:.2f} % on time, ")
        + f"{100 * h.missed_fraction:.2f} % "
        f"missed ({t['overruns']:.0f} overruns, worst {t['worst_late_ms']:.1f} ms late), "
        f"watchdog tripped {t['watchdog_trips']:.0f} times ({t['unactuated_ms']:.0f} ms under "
        f"zero torque); {h.reports} reports: {h.ok} OK, {h.warn} WARN, {h.error} ERROR"
    )
    return f"[yellow]{text}[/]" if h.warn or h.error else text


def render_table(reports: Sequence[BagReport], console: Console | None = None) -> None:
    """Print the metrics of several bags side by side (bags as columns, like Table 1).

    Parameters
    ----------
    reports : sequence of BagReport
        One per bag, in column order.
    console : rich.console.Console, optional
        Where to print; a new stdout console when None.
    """
    out = console or Console()
    table = Table(title="Quantitative analysis (Table 1 style)", show_lines=False)
    table.add_column("metric")
    table.add_column("unit")
    table.add_column("joint")
    for r in reports:
        table.add_column(r.label, justify="right")
    keys: list[tuple[str, str]] = []
    values: dict[tuple[str, str], list[list[float]]] = {}
    for i, r in enumerate(reports):
        for name, unit, vals in _metric_rows(r):
            if (name, unit) not in values:
                keys.append((name, unit))
                values[(name, unit)] = [[] for _ in reports]
            values[(name, unit)][i] = vals
    n_joints = max(len(r.series.joints) for r in reports)
    for key in keys:
        for j in range(n_joints):
            cells = [_fmt(v[j]) if j < len(v) else "" for v in values[key]]
            table.add_row(key[0] if j == 0 else "", key[1] if j == 0 else "", str(j + 1), *cells)
        table.add_section()
    out.print(table)
    for r in reports:
        m = r.metrics
        w0, w1 = r.window_manoeuvre
        out.print(
            f"[bold]{r.label}[/]: {r.series.source} — window t-t0 ∈ [{w0:g}, {w1:g}] s "
            f"(t ∈ [{m.window[0]:g}, {m.window[1]:g}] s, {m.n_samples} samples), t0 = {m.t0:g} s, "
            f"tf = {m.tf:g} s, τmax = {m.tau_max:g} N m, torque from {r.series.tau_source}"
            + (f", {r.dropped} samples without e1/τ left out" if r.dropped else "")
            + (
                f", [yellow]{r.missing} samples missing in gaps (longest step "
                f"{r.largest_gap_s * 1e3:.3g} ms)[/]"
                if r.missing
                else ""
            )
        )
        if r.plant_loop is not None:
            out.print(_loop_line(r.label, r.plant_loop))
    out.print(ISV_NOTE)
