"""PNG figures of a sweep (matplotlib Agg, no pyplot), one curve per controller.

- ``iae_ecdf.png``: empirical CDF of the IAE ∫|e1| dt per joint [rad s] (log axis), over the
  whole run (top; dominated by the initial error, which every law removes by t0 + tf) and over
  t >= t0 + tf only (bottom; the tracking once converged): the fraction of runs whose IAE is at
  most x. Diverged runs count as IAE = inf, so a curve that
  ends below 1 tells how many diverged.
- ``iae_hist.png``: histogram of the IAE summed over the joints [rad s] (log bins, finite runs).
Axes go logarithmic when the values span 20x or more (linear otherwise).
- ``error_after_tf_ecdf.png``: empirical CDF of max_j max_{t >= t0+tf} |e1_j| [rad] with the
  tolerance marked: the curve's height at the tolerance is the fraction of runs that met tf.
Each file is written to a temporary name and renamed (never left half written).
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Mapping
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.ticker import NullFormatter
from numpy.typing import NDArray

from tvsmc_ros.core.batch import BatchResult

DPI = 100
_COLOURS = ("tab:blue", "tab:red", "tab:green", "tab:purple", "tab:orange", "tab:brown")


def ecdf(values: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """(x, F) of the empirical CDF: sorted finite values and the fraction of *all* runs <= x.

    Non-finite values (diverged runs) are not plotted but count in the denominator.
    """
    v = np.asarray(values, dtype=np.float64).ravel()
    n = v.size
    x = np.sort(v[np.isfinite(v)])
    return x, np.arange(1, x.size + 1) / max(n, 1)


def _save(fig: Figure, path: Path) -> Path:
    FigureCanvasAgg(fig)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=".png", dir=path.parent)
    os.close(fd)
    try:
        fig.savefig(tmp, format="png", dpi=DPI)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return path


def _label(mode: str, r: BatchResult) -> str:
    nd = int(r.diverged.sum())
    return f"{mode} ({nd} diverged)" if nd else mode


def _step(ax: Axes, values: NDArray[np.float64], colour: str, label: str) -> None:
    x, f = ecdf(values)
    if x.size:
        ax.step(
            np.concatenate(([x[0]], x)),
            np.concatenate(([0.0], f)),
            where="post",
            color=colour,
            label=label,
        )


def _log_x(ax: Axes) -> None:
    """Log x axis (labels on the decades) once the data span 20x or more, else linear.

    Call after plotting: it reads the data limits. Within less than a decade and a half a log
    axis has no decade label and its minor labels overlap.
    """
    lo, hi = ax.dataLim.intervalx
    if lo > 0.0 and hi / lo < 20.0:
        return
    ax.set_xscale("log")
    ax.xaxis.set_minor_formatter(NullFormatter())


def _positive_floor(values: NDArray[np.float64]) -> NDArray[np.float64]:
    """Values for a log axis: exact zeros moved to the smallest positive finite value."""
    v = np.asarray(values, dtype=np.float64).copy()
    pos = v[np.isfinite(v) & (v > 0)]
    floor = pos.min() if pos.size else 1e-12
    v[v <= 0] = floor
    return v


def iae_ecdf_figure(results: Mapping[str, BatchResult], title: str) -> Figure:
    """ECDF of the IAE per joint and controller: whole run (top) and after t0 + tf (bottom)."""
    fig = Figure(figsize=(11, 8))
    axes = fig.subplots(2, 2, sharey=True)
    tf = next(iter(results.values())).tf
    rows = (("iae", "whole run"), ("iae_after_tf", f"t >= t0 + {tf:g} s"))
    for row, (name, window) in enumerate(rows):
        for j in range(2):
            ax = axes[row, j]
            for i, (mode, r) in enumerate(results.items()):
                _step(
                    ax,
                    _positive_floor(getattr(r, name)[:, j]),
                    _COLOURS[i % len(_COLOURS)],
                    _label(mode, r),
                )
            _log_x(ax)
            ax.set_xlabel(f"IAE joint {j + 1}, {window}:  ∫|e1| dt [rad s]")
            ax.grid(True, which="both", alpha=0.3)
            ax.set_ylim(0.0, 1.02)
        axes[row, 0].set_ylabel("fraction of runs with IAE <= x [-]")
    axes[0, 0].legend(loc="lower right", fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    return fig


def iae_hist_figure(results: Mapping[str, BatchResult], title: str) -> Figure:
    """Histogram of the IAE summed over joints per controller (log bins, finite runs)."""
    fig = Figure(figsize=(7.5, 4.5))
    ax = fig.subplots()
    totals = {m: _positive_floor(r.iae.sum(axis=1)) for m, r in results.items()}
    finite = np.concatenate([v[np.isfinite(v)] for v in totals.values()])
    if finite.size:
        lo, hi = finite.min(), finite.max()
        hi = hi * 1.0001 if hi > lo else lo * 10.0
        bins = np.geomspace(lo, hi, 41)
        for i, (mode, v) in enumerate(totals.items()):
            ax.hist(
                v[np.isfinite(v)],
                bins=bins.tolist(),
                histtype="step",
                linewidth=1.5,
                color=_COLOURS[i % len(_COLOURS)],
                label=_label(mode, results[mode]),
            )
        _log_x(ax)
    ax.set_xlabel("IAE summed over joints  Σ_j ∫|e1_j| dt [rad s]")
    ax.set_ylabel("number of runs [-]")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(loc="upper right", fontsize=8)
    ax.set_title(title)
    fig.tight_layout()
    return fig


def error_after_tf_figure(results: Mapping[str, BatchResult], title: str) -> Figure:
    """ECDF of the largest |e1| after t0 + tf, tolerance marked."""
    fig = Figure(figsize=(7.5, 4.5))
    ax = fig.subplots()
    first = next(iter(results.values()))
    for i, (mode, r) in enumerate(results.items()):
        frac = float(r.met_tf.mean())
        _step(
            ax,
            _positive_floor(r.max_e1_after_tf.max(axis=1)),
            _COLOURS[i % len(_COLOURS)],
            f"{_label(mode, r)}: {100 * frac:.1f} % met tf",
        )
    ax.axvline(
        first.tol, color="k", linestyle="--", linewidth=1.0, label=f"tol = {first.tol:g} rad"
    )
    _log_x(ax)
    ax.set_xlabel(f"max over joints and t >= t0 + {first.tf:g} s of |e1| [rad]")
    ax.set_ylabel("fraction of runs with error <= x [-]")
    ax.set_ylim(0.0, 1.02)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(loc="lower right", fontsize=8)
    ax.set_title(title)
    fig.tight_layout()
    return fig


def write_plots(results: Mapping[str, BatchResult], out_dir: Path, title: str) -> list[Path]:
    """Write the three figures into ``out_dir`` (created if needed); return their paths."""
    if not results:
        raise ValueError("no results to plot")
    out_dir.mkdir(parents=True, exist_ok=True)
    return [
        _save(iae_ecdf_figure(results, title), out_dir / "iae_ecdf.png"),
        _save(iae_hist_figure(results, title), out_dir / "iae_hist.png"),
        _save(error_after_tf_figure(results, title), out_dir / "error_after_tf_ecdf.png"),
    ]
