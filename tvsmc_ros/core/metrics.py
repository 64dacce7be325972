"""Tracking and control-effort metrics of one experiment (paper eqs 87-88 and Table 1).

Pure numpy, no ROS. Used by the offline simulator (``tvsmc sim``) and by the bag analysis.

Conventions
-----------
* ``t`` (N,) [s] are the controller's sample instants, strictly increasing.
* ``e1`` (N, n) [rad] is the tracking error ``q - q_d`` at those instants. Between samples it is
  taken as the linear interpolant.
* ``tau`` (N, n) [N m] is the commanded torque, held constant over ``[t_k, t_{k+1})``
  (zero-order hold, as the plant applies it). The value at the last sample holds after the
  recording ends and therefore enters no integral.
* The **window** ``(t_start, t_end)`` [s] defaults to ``(t[0], t[-1])``. The paper integrates
  "from 0 to tf" but does not say whether Table 1 uses the manoeuvre time ``tf`` or the whole
  run, so every result carries the window it used.

Integration rules
-----------------
* ``IAE = ∫ |e1| dt`` [rad s] over the window: the exact integral of the absolute value of the
  linear interpolant of ``e1`` (trapezoid rule on every segment, with a segment that crosses
  zero split at the crossing, so a piecewise-linear error gives the exact value). Window edges
  that fall between samples are interpolated.
* ``ISV = ∫ τ² dt`` [N² m² s] over the window: exact for the zero-order hold,
  ``Σ τ_k² |[t_k, t_{k+1}) ∩ window|``.

ISV units: for any controller that holds the paper's arm against gravity, ``∫ τ² dt`` in SI
units is of order 10³ N² m² s, so the 0.1-0.5 values printed in the paper's Table 1 cannot be
``∫ τ² dt`` in SI units (see /work/shared/paper/NOTES.md). This module reports ``∫ τ² dt`` as
eq 88 defines it, in SI units, and does not rescale it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from tvsmc_ros.core.json_numbers import finite_list, finite_or_none

__all__ = ["Metrics", "MetricsError", "compute_metrics"]

SATURATION_TOLERANCE = 1e-9
"""|tau| >= tau_max * (1 - SATURATION_TOLERANCE) counts as saturated when flags are absent."""

Floats = tuple[float, ...]


class MetricsError(ValueError):
    """The inputs of :func:`compute_metrics` are not a valid experiment record."""


@dataclass(frozen=True)
class Metrics:
    """Metrics of one experiment, one entry per joint in every tuple.

    Attributes
    ----------
    iae : tuple of float
        ``∫ |e1| dt`` over the window [rad s].
    isv : tuple of float
        ``∫ τ² dt`` over the window, zero-order hold [N² m² s].
    settle_time : dict of float to tuple of float
        Threshold [rad] -> time [s], measured from ``t0``, of the first sample of the final run of
        window samples with ``|e1| < threshold`` (NaN when the last window sample is not below).
    e1_at_tf : tuple of float
        ``|e1|`` [rad] at the sample nearest ``t0 + tf`` (NaN when outside the data).
    max_e1_after_tf : tuple of float
        Largest ``|e1|`` [rad] over window samples with ``t >= t0 + tf`` (NaN when none).
    peak_tau : tuple of float
        Largest ``|τ|`` [N m] over window samples.
    saturated_fraction : tuple of float
        Fraction of window samples whose command was saturated [-].
    chattering_index : tuple of float
        Total variation of τ per second, ``Σ |τ_{k+1} - τ_k| / (t_end - t_start)`` over consecutive
        window samples [N m / s].
    window : tuple of float
        ``(t_start, t_end)`` [s] actually used.
    t0 : float
        Manoeuvre start [s].
    tf : float
        Manoeuvre (convergence) time [s] after ``t0``.
    tau_max : float
        Actuator limit [N m].
    n_samples : int
        Number of samples inside the window.
    """

    iae: Floats
    isv: Floats
    settle_time: dict[float, Floats]
    e1_at_tf: Floats
    max_e1_after_tf: Floats
    peak_tau: Floats
    saturated_fraction: Floats
    chattering_index: Floats
    window: tuple[float, float]
    t0: float
    tf: float
    tau_max: float
    n_samples: int

    @property
    def n_joints(self) -> int:
        """Number of joints."""
        return len(self.iae)

    def to_dict(self) -> dict[str, Any]:
        """JSON-safe dictionary (NaN and inf become None, thresholds become ``"%g"`` keys)."""
        return {
            "iae": finite_list(self.iae),
            "isv": finite_list(self.isv),
            "settle_time": {f"{k:g}": finite_list(v) for k, v in self.settle_time.items()},
            "e1_at_tf": finite_list(self.e1_at_tf),
            "max_e1_after_tf": finite_list(self.max_e1_after_tf),
            "peak_tau": finite_list(self.peak_tau),
            "saturated_fraction": finite_list(self.saturated_fraction),
            "chattering_index": finite_list(self.chattering_index),
            "window": finite_list(self.window),
            "t0": finite_or_none(self.t0),
            "tf": finite_or_none(self.tf),
            "tau_max": finite_or_none(self.tau_max),
            "n_samples": self.n_samples,
            "units": {
                "iae": "rad s",
                "isv": "N^2 m^2 s",
                "settle_time": "s from t0",
                "e1_at_tf": "rad",
                "max_e1_after_tf": "rad",
                "peak_tau": "N m",
                "saturated_fraction": "1",
                "chattering_index": "N m / s",
                "window": "s",
            },
        }


def _as_2d(name: str, value: ArrayLike, n_rows: int) -> NDArray[np.float64]:
    arr = np.asarray(value, dtype=np.float64)
    if arr.ndim == 1:
        arr = arr[:, None]
    if arr.ndim != 2 or arr.shape[0] != n_rows or arr.shape[1] < 1:
        raise MetricsError(f"{name} must have shape ({n_rows}, n) or ({n_rows},), got {arr.shape}")
    return arr


def _check_time(t: ArrayLike) -> NDArray[np.float64]:
    arr = np.asarray(t, dtype=np.float64)
    if arr.ndim != 1 or arr.size < 2:
        raise MetricsError(f"t must be a 1-D array of at least 2 samples, got shape {arr.shape}")
    # One pass: a NaN fails every comparison, so a strictly increasing t holds none, and its
    # only possible infinities are its ends.
    increasing = bool(np.all(arr[1:] > arr[:-1]))
    if not (increasing and math.isfinite(arr[0]) and math.isfinite(arr[-1])):
        if not np.all(np.isfinite(arr)):
            raise MetricsError("t must be finite (no NaN or inf)")
        raise MetricsError("t must be strictly increasing")
    return arr


def _finite_param(name: str, value: float, *, positive: bool) -> float:
    v = float(value)
    if not math.isfinite(v) or (positive and v <= 0.0):
        rule = "finite and > 0" if positive else "finite"
        raise MetricsError(f"{name}={value!r} must be {rule}")
    return v


def _resolve_window(
    t: NDArray[np.float64], window: tuple[float, float] | None
) -> tuple[float, float]:
    if window is None:
        return float(t[0]), float(t[-1])
    if len(window) != 2:
        raise MetricsError(f"window must be (t_start, t_end), got {window!r}")
    a, b = float(window[0]), float(window[1])
    if not (math.isfinite(a) and math.isfinite(b)) or not a < b:
        raise MetricsError(f"window {window!r} must be finite with t_start < t_end")
    if a < t[0] or b > t[-1]:
        raise MetricsError(f"window ({a:g}, {b:g}) s lies outside the data ({t[0]:g}, {t[-1]:g}) s")
    return a, b


def _interp_at(t: NDArray[np.float64], y: NDArray[np.float64], x: float) -> NDArray[np.float64]:
    """Linear interpolation of the samples ``y`` (N,) at time ``x`` (t[0] <= x <= t[-1])."""
    k = int(np.clip(np.searchsorted(t, x, side="right") - 1, 0, t.size - 2))
    w = (x - t[k]) / (t[k + 1] - t[k])
    out: NDArray[np.float64] = y[k] + w * (y[k + 1] - y[k])
    return out


def _abs_linear_integral(
    t: NDArray[np.float64], y: NDArray[np.float64], a: float, b: float
) -> float:
    """Exact ∫_a^b |y| dt of the linear interpolant of one contiguous column ``y`` (N,).

    Sums are numpy's pairwise sums, never BLAS (``np.dot``, ``@``): OpenBLAS picks its kernel
    by CPU (and ``OPENBLAS_CORETYPE``), and two processes on one machine gave sums differing in
    the last bit; numpy's sum depends on the values and their order only.
    """
    if a == t[0] and b == t[-1]:
        tt, yy = t, y
    else:
        inner = slice(int(np.searchsorted(t, a, "right")), int(np.searchsorted(t, b, "left")))
        tt = np.concatenate(([a], t[inner], [b]))
        yy = np.concatenate(([_interp_at(t, y, a)], y[inner], [_interp_at(t, y, b)]))
    dt = np.diff(tt)
    ay = np.abs(yy)
    total = ay[:-1] + ay[1:]
    out = 0.5 * np.sum(dt * total)  # trapezoid of |y| on every segment (see above)
    # Segments crossing zero, split exactly; on them both ends are non-zero, so s > 0.
    (k,) = np.nonzero(yy[:-1] * yy[1:] < 0.0)
    if k.size:
        y0, y1, s = ay[k], ay[k + 1], total[k]
        out += np.sum(dt[k] * ((y0 * y0 + y1 * y1) / (2.0 * s) - 0.5 * s))
    return float(out)


def _zoh_square_integral(overlap: NDArray[np.float64], tau: NDArray[np.float64]) -> float:
    """Exact Σ τ_k² |[t_k, t_{k+1}) ∩ [a, b)| (zero-order hold) of one contiguous column
    ``tau`` (N,), given the overlaps of its hold intervals with the window (N - 1,)."""
    held = tau[:-1]
    return float(np.sum(overlap * held * held))  # not np.dot: see _abs_linear_integral


# Per-column reductions: one contiguous 1-D pass per joint. numpy's axis-0 reduction of a
# C-ordered (N, 2) array runs about 8x slower on a long record (3.6 M samples: 147 vs 19 ms),
# and so does every elementwise operation on a strided column; max, min and counts are exact,
# so the values are the same either way.
def _nearest(t: NDArray[np.float64], x: float) -> int:
    """First index of the minimum of ``|t - x|`` (``np.argmin``'s choice), t increasing.

    ``|t - x|`` falls then rises along an increasing ``t`` (also as rounded), so its
    minimisers are one run beside ``searchsorted``; a few samples around it are searched, and
    the whole array only when the run reaches the left edge of those.
    """
    k = int(np.searchsorted(t, x))
    lo = max(k - 4, 0)
    r = lo + int(np.argmin(np.abs(t[lo : k + 4] - x)))
    if r == lo and lo > 0:
        r = int(np.argmin(np.abs(t - x)))
    return r


def _settle_time(
    t_w: NDArray[np.float64], abs_e: NDArray[np.float64], threshold: float, t0: float
) -> float:
    """Time [s] from ``t0`` of the first sample of the final run below ``threshold``."""
    above = ~(abs_e < threshold)  # NaN counts as not settled
    if not above.any():
        return float(t_w[0] - t0)
    last = above.size - 1 - int(np.argmax(above[::-1]))
    return math.nan if last == above.size - 1 else float(t_w[last + 1] - t0)


def compute_metrics(
    t: ArrayLike,
    e1: ArrayLike,
    tau: ArrayLike,
    *,
    tf: float,
    tau_max: float,
    t0: float = 0.0,
    window: tuple[float, float] | None = None,
    saturated: ArrayLike | None = None,
    thresholds: Sequence[float] = (1e-2, 1e-3),
) -> Metrics:
    """Compute the metrics of one experiment.

    Parameters
    ----------
    t : array_like, shape (N,)
        Sample instants [s], finite and strictly increasing, N >= 2.
    e1 : array_like, shape (N, n) or (N,)
        Position tracking error ``q - q_d`` [rad] at the samples (linear between samples).
    tau : array_like, shape (N, n) or (N,)
        Commanded torque [N m]; sample k is held over ``[t_k, t_{k+1})`` (zero-order hold).
    tf : float
        Manoeuvre time [s] after ``t0`` (the paper's prescribed convergence time).
    tau_max : float
        Actuator limit [N m], > 0.
    t0 : float, optional
        Manoeuvre start [s]; settling times are measured from it. Default 0.
    window : (float, float), optional
        Integration window ``(t_start, t_end)`` [s] inside ``[t[0], t[-1]]``.
        Default ``(t[0], t[-1])``.
    saturated : array_like, shape (N, n) or (N,), optional
        Per-sample saturation flags (non-zero = saturated). When absent a sample counts as
        saturated when ``|tau| >= tau_max * (1 - 1e-9)``.
    thresholds : sequence of float, optional
        Error thresholds [rad] for the settling times. Default ``(1e-2, 1e-3)``.

    Returns
    -------
    Metrics
        Per-joint metrics (see :class:`Metrics`); window and integration rules in the module
        docstring. ISV is ``∫ τ² dt`` in SI units [N² m² s]; the paper's 0.1-0.5 values cannot
        be that quantity.

    Raises
    ------
    MetricsError
        On inconsistent shapes, non-finite or non-increasing ``t``, a window outside the data,
        or non-finite parameters.
    """
    tt = _check_time(t)
    err = _as_2d("e1", e1, tt.size)
    trq = _as_2d("tau", tau, tt.size)
    if trq.shape != err.shape:
        raise MetricsError(f"tau shape {trq.shape} differs from e1 shape {err.shape}")
    tf_v = _finite_param("tf", tf, positive=True)
    tau_max_v = _finite_param("tau_max", tau_max, positive=True)
    t0_v = _finite_param("t0", t0, positive=False)
    thr = tuple(_finite_param("threshold", x, positive=True) for x in thresholds)
    a, b = _resolve_window(tt, window)
    if saturated is not None:
        sat = _as_2d("saturated", saturated, tt.size)
        if sat.shape != err.shape:
            raise MetricsError(f"saturated shape {sat.shape} differs from e1 shape {err.shape}")

    in_w = slice(int(np.searchsorted(tt, a, "left")), int(np.searchsorted(tt, b, "right")))
    t_w = tt[in_w]
    duration = b - a
    n = err.shape[1]
    nan_row = (math.nan,) * n

    t_tf = t0_v + tf_v
    if tt[0] <= t_tf <= tt[-1]:
        e_at_tf = tuple(float(x) for x in np.abs(err[_nearest(tt, t_tf)]))
    else:
        e_at_tf = nan_row
    k_tf = int(np.searchsorted(t_w, t_tf, "left"))  # t_w increases: [k_tf:] is t >= t0 + tf
    # Per joint, one contiguous copy of its columns and 1-D passes over it (the note above
    # _nearest); the window's reductions run on slices of the same copies.
    overlap = np.clip(np.minimum(tt[1:], b) - np.maximum(tt[:-1], a), 0.0, None)
    iae: list[float] = []
    isv: list[float] = []
    settle: dict[float, list[float]] = {x: [] for x in thr}
    max_after: list[float] = []
    peak: list[float] = []
    variation: list[float] = []
    fraction: list[float] = []
    for j in range(n):
        e_col = np.ascontiguousarray(err[:, j])
        tau_col = np.ascontiguousarray(trq[:, j])
        iae.append(_abs_linear_integral(tt, e_col, a, b))
        isv.append(_zoh_square_integral(overlap, tau_col))
        if not t_w.size:
            continue
        e_j = np.abs(e_col[in_w])
        tau_j = tau_col[in_w]
        for x in thr:
            settle[x].append(_settle_time(t_w, e_j, x, t0_v))
        max_after.append(float(e_j[k_tf:].max()) if k_tf < t_w.size else math.nan)
        peak.append(float(np.maximum(tau_j.max(), -tau_j.min())))
        variation.append(float(np.abs(np.diff(tau_j)).sum()) if t_w.size > 1 else 0.0)
        if saturated is None:
            hits = np.count_nonzero(np.abs(tau_j) >= tau_max_v * (1.0 - SATURATION_TOLERANCE))
        else:
            hits = np.count_nonzero(sat[in_w, j])  # non-zero (NaN included) = saturated
        fraction.append(hits / t_w.size)

    return Metrics(
        iae=tuple(iae),
        isv=tuple(isv),
        settle_time={x: tuple(v) for x, v in settle.items()}
        if t_w.size
        else {x: nan_row for x in thr},
        e1_at_tf=e_at_tf,
        max_e1_after_tf=tuple(max_after) if t_w.size else nan_row,
        peak_tau=tuple(peak) if t_w.size else nan_row,
        saturated_fraction=tuple(fraction) if t_w.size else nan_row,
        chattering_index=tuple(v / duration for v in variation) if t_w.size else (0.0,) * n,
        window=(a, b),
        t0=t0_v,
        tf=tf_v,
        tau_max=tau_max_v,
        n_samples=int(t_w.size),
    )
