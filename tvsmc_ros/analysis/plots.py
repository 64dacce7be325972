"""PNG figures of recorded experiments, like the paper's figures (matplotlib Agg, no pyplot).

Per bag: positions and velocities vs reference, tracking errors (with a log |e1| panel), sliding
surface, torques with ±τmax, adaptive estimates. Across bags (paper figs 17-19): positions,
surfaces and torques of every controller overlaid. Time axes are manoeuvre time ``t - t0`` [s].
Long records are decimated to a min/max envelope per pixel column so chattering stays visible.
Each file is written to a temporary name and renamed, so an existing figure is never left half
written.
"""

from __future__ import annotations

import os
import re
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from numpy.typing import NDArray

from tvsmc_ros.analysis.report import BagReport

__all__ = ["write_plots"]

DPI = 100
MAX_POINTS = 4000
_COLOURS = ("tab:blue", "tab:red", "tab:green", "tab:purple", "tab:orange", "tab:brown")


def _envelope(
    t: NDArray[np.float64], y: NDArray[np.float64], max_points: int = MAX_POINTS
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Min/max envelope of ``y`` (N,) in buckets, at most ``max_points`` points (NaN where a
    bucket holds NaN only)."""
    n = t.size
    if n <= max_points:
        return t, y
    b = int(np.ceil(n / (max_points // 2)))
    m = n // b
    tb = t[: m * b].reshape(m, b)
    # One contiguous copy first (a no-op for a contiguous series; a column of a C-ordered
    # (N, n) block such as q_d is strided), then
    # fmin/fmax, which skip NaN like nanmin/nanmax without their masked copies: the same
    # values at about half the time on 3.6 M samples.
    yb = np.ascontiguousarray(y[: m * b]).reshape(m, b)
    lo, hi = np.fmin.reduce(yb, axis=1), np.fmax.reduce(yb, axis=1)
    tt = np.repeat(tb[:, b // 2], 2)
    yy = np.empty(2 * m)
    yy[0::2], yy[1::2] = lo, hi
    return tt, yy


def _plot(ax: Axes, t: NDArray[Any], y: NDArray[Any], **kw: object) -> None:
    tt, yy = _envelope(t, y)
    ax.plot(tt, yy, **kw)  # type: ignore[arg-type]


def _title(r: BagReport) -> str:
    parts = [r.label]
    if r.series.controller and r.series.controller != r.label:
        parts.append(f"controller {r.series.controller}")
    gravity = r.series.labels.get("gravity")
    parts.append(f"gravity form {gravity}" if gravity else "gravity form not recorded")
    return ", ".join(parts)


def _figure(rows: int, cols: int, title: str) -> tuple[Figure, NDArray[Any]]:
    width = 9.0 if cols == 1 else 5.0 * cols + 1.0
    fig = Figure(figsize=(width, 2.6 * rows + 1.0), dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    axes = np.asarray(fig.subplots(rows, cols, squeeze=False, sharex=True))
    fig.suptitle(title, fontsize=12)
    for ax in axes.ravel():
        ax.grid(True, alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("t - t0 [s]")
    return fig, axes


def _save(fig: Figure, path: Path) -> Path:
    fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=".png", dir=path.parent)
    os.close(fd)
    try:
        fig.savefig(tmp, dpi=DPI)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def _tm(r: BagReport) -> NDArray[np.float64]:
    return r.series.t - r.metrics.t0


def _positions(r: BagReport) -> Figure:
    s, t = r.series, _tm(r)
    fig, axes = _figure(2, len(s.joints), f"Positions and velocities\n{_title(r)}")
    for j, name in enumerate(s.joints):
        _plot(axes[0, j], t, s.q[:, j], color="tab:blue", lw=1.2, label=f"$q_{{{j + 1}}}$")
        _plot(axes[0, j], t, s.q_d[:, j], color="k", ls="--", lw=1.0, label=f"$q_{{{j + 1}d}}$")
        _plot(axes[1, j], t, s.qdot[:, j], color="tab:blue", lw=1.2, label=f"$\\dot q_{{{j + 1}}}$")
        _plot(
            axes[1, j],
            t,
            s.qdot_d[:, j],
            color="k",
            ls="--",
            lw=1.0,
            label=f"$\\dot q_{{{j + 1}d}}$",
        )
        axes[0, j].set_title(name)
        axes[0, j].set_ylabel("position [rad]")
        axes[1, j].set_ylabel("velocity [rad/s]")
        for ax in axes[:, j]:
            ax.legend(loc="best", fontsize=8)
    return fig


def _errors(r: BagReport) -> Figure:
    s, t = r.series, _tm(r)
    e2 = s.fields.get("e2", s.qdot - s.qdot_d)
    fig, axes = _figure(3, 1, f"Tracking errors\n{_title(r)}")
    for j, name in enumerate(s.joints):
        c = _COLOURS[j % len(_COLOURS)]
        _plot(axes[0, 0], t, s.e1[:, j], color=c, lw=1.1, label=f"$e_1$ {name}")
        with np.errstate(divide="ignore"):
            _plot(axes[1, 0], t, np.abs(s.e1[:, j]), color=c, lw=1.1, label=f"$|e_1|$ {name}")
        _plot(axes[2, 0], t, e2[:, j], color=c, lw=1.1, label=f"$e_2$ {name}")
    axes[1, 0].set_yscale("log")
    for thr in r.metrics.settle_time:
        axes[1, 0].axhline(thr, color="grey", ls=":", lw=0.8)
    for ax in axes[:, 0]:
        ax.axvline(r.metrics.tf, color="grey", ls="--", lw=0.8)
        ax.legend(loc="best", fontsize=8)
    axes[0, 0].set_ylabel("$e_1 = q - q_d$ [rad]")
    axes[1, 0].set_ylabel("$|e_1|$ [rad], log scale")
    axes[2, 0].set_ylabel("$e_2 = \\dot q - \\dot q_d$ [rad/s]")
    return fig


def _surface(r: BagReport) -> Figure | None:
    s, t = r.series, _tm(r)
    if "s" not in s.fields:
        return None
    fig, axes = _figure(1, 1, f"Sliding surface\n{_title(r)}")
    ax = axes[0, 0]
    for j, name in enumerate(s.joints):
        _plot(ax, t, s.fields["s"][:, j], color=_COLOURS[j % len(_COLOURS)], lw=1.1, label=name)
    ax.set_ylabel("$s$ [rad/s]")
    ax.legend(loc="best", fontsize=8)
    return fig


def _torques(r: BagReport) -> Figure:
    s, t = r.series, _tm(r)
    n = len(s.joints)
    fig, axes = _figure(n, 1, f"Control torques\n{_title(r)}")
    for j, name in enumerate(s.joints):
        ax = axes[j, 0]
        if "tau_unsat" in s.fields:
            _plot(
                ax,
                t,
                s.fields["tau_unsat"][:, j],
                color="tab:orange",
                lw=0.8,
                alpha=0.6,
                label=r"$\tau$ before saturation",
            )
        _plot(
            ax,
            t,
            s.tau[:, j],
            color="tab:blue",
            lw=1.1,
            label=r"$\tau$ commanded, $\pm\tau_{max}$ dashed",
        )
        for sign in (1, -1):
            ax.axhline(sign * r.metrics.tau_max, color="k", ls="--", lw=0.8)
        ax.set_ylabel(f"$\\tau$ {name} [N m]")
        ax.legend(loc="best", fontsize=8)
    return fig


_ESTIMATE_UNITS = {
    "delta": (r"$\Delta$", "rad/s²"),
    "d0": (r"$d_0$", "N m"),
    "d1": (r"$d_1$", "N m/rad"),
    "d2": (r"$d_2$", "N m s²/rad²"),
}


def _estimates(r: BagReport) -> Figure | None:
    s, t = r.series, _tm(r)
    names = list(r.estimates)
    if not names:
        return None
    cols = 2 if len(names) > 2 else 1
    rows = -(-len(names) // cols)
    fig, axes = _figure(rows, cols, f"Switching gain and adaptive estimates\n{_title(r)}")
    for ax in axes.ravel()[len(names) :]:
        ax.set_visible(False)
    for i, k in enumerate(names):
        ax = axes.ravel()[i]
        # per joint, contiguous (the analysis reads the diagnostics column-major, so these
        # are views): np.allclose(row, row[:, :1]) on an (N, n) row took 0.8 s per estimate
        # on a 1-hour bag, this 0.1 s
        joint = [np.ascontiguousarray(s.fields[k][:, j]) for j in range(s.fields[k].shape[1])]
        same = all(np.allclose(c, joint[0], equal_nan=True) for c in joint[1:])
        symbol, unit = _ESTIMATE_UNITS.get(k, (k, "-"))
        for j in range(1 if same else len(joint)):
            label = symbol if same else f"{symbol} joint {j + 1}"
            _plot(ax, t, joint[j], color=_COLOURS[j % len(_COLOURS)], lw=1.1, label=label)
        ax.set_ylabel(f"{symbol} [{unit}]")
        ax.legend(loc="best", fontsize=8)
    return fig


def _overlay(reports: Sequence[BagReport], what: str) -> Figure | None:
    n = max(len(r.series.joints) for r in reports)
    titles = {"q": "positions", "s": "sliding surfaces", "tau": "control torques"}
    fig, axes = _figure(n, 1, f"Comparison of controllers: {titles[what]}")
    any_line = False
    for i, r in enumerate(reports):
        s, t = r.series, _tm(r)
        c = _COLOURS[i % len(_COLOURS)]
        for j in range(len(s.joints)):
            ax = axes[j, 0]
            y = {"q": s.q, "tau": s.tau}.get(what, s.fields.get("s"))
            if y is None:
                continue
            _plot(ax, t, y[:, j], color=c, lw=1.1, label=r.label)
            any_line = True
            if what == "q" and i == 0:
                _plot(ax, t, s.q_d[:, j], color="k", ls="--", lw=1.0, label="reference")
    if not any_line:
        return None
    units = {"q": "$q_{{{j}}}$ [rad]", "s": "$s_{{{j}}}$ [rad/s]", "tau": "$\\tau_{{{j}}}$ [N m]"}
    for j in range(n):
        axes[j, 0].set_ylabel(units[what].format(j=j + 1))
        if what == "tau":
            tau_max = reports[0].metrics.tau_max
            for sign in (1, -1):
                axes[j, 0].axhline(sign * tau_max, color="k", ls="--", lw=0.8)
        axes[j, 0].legend(loc="best", fontsize=8)
    return fig


def _slug(label: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", label).strip("_") or "bag"


def write_plots(reports: Sequence[BagReport], out_dir: Path) -> list[Path]:
    """Write the per-bag figures and, for several bags, the overlays into ``out_dir``.

    Parameters
    ----------
    reports : sequence of BagReport
        Analysed bags.
    out_dir : Path
        Output directory (created if missing).

    Returns
    -------
    list of Path
        Files written.
    """
    out_dir.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []
    for r in reports:
        slug = _slug(r.label)
        figs = {
            "positions": _positions(r),
            "errors": _errors(r),
            "surface": _surface(r),
            "torques": _torques(r),
            "estimates": _estimates(r),
        }
        for name, fig in figs.items():
            if fig is not None:
                written.append(_save(fig, out_dir / f"{slug}_{name}.png"))
    if len(reports) > 1:
        for what, name in (("q", "positions"), ("s", "surface"), ("tau", "torques")):
            fig = _overlay(reports, what)
            if fig is not None:
                written.append(_save(fig, out_dir / f"overlay_{name}.png"))
    return written
