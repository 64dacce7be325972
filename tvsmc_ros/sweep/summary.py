"""Aggregating sweep results per controller into a JSON-ready summary.

Per controller: how many runs met tf (|e1| < tol on both joints at every sample t >= t0 + tf and
no divergence), that fraction with a 95 % Wilson score interval, the number of diverged runs, and
quantiles of the IAE per joint and summed over joints [rad s] (whole run; and summed, over
[t0 + tf, end] only), of the largest |e1| after tf [rad],
of the settling time into the tolerance band [s] and of the peak |τ_cmd| [N m]. Diverged runs
enter the quantiles as +inf (so a quantile above the finite runs is reported as null); the JSON
has no inf or NaN, only null.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from tvsmc_ros.core.batch import BatchResult
from tvsmc_ros.core.json_numbers import finite_or_none

#: Quantiles reported for each distribution.
QUANTILES = (0.0, 0.05, 0.25, 0.5, 0.75, 0.95, 1.0)


def wilson_interval(successes: int, n: int, z: float = 1.959964) -> tuple[float, float]:
    """95 % (z = 1.96) Wilson score interval of a binomial proportion successes/n."""
    if n <= 0:
        return (math.nan, math.nan)
    p = successes / n
    den = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1.0 - p) / n + z * z / (4 * n * n)) / den
    return (max(0.0, centre - half), min(1.0, centre + half))


def quantiles(values: np.ndarray) -> dict[str, float | None]:
    """{"q0", "q5", ..., "q100"} of ``values``: NaN dropped, +inf kept (null when not finite).

    Linear interpolation between order statistics (numpy's default ``linear`` method), written
    out so that a quantile next to an infinite value is inf rather than NaN.
    """
    v = np.sort(np.asarray(values, dtype=np.float64).ravel())
    v = v[~np.isnan(v)]
    out: dict[str, float | None] = {}
    for q in QUANTILES:
        key = f"q{round(q * 100)}"
        if v.size == 0:
            out[key] = None
            continue
        h = q * (v.size - 1)
        lo = int(math.floor(h))
        hi = min(lo + 1, v.size - 1)
        w = h - lo
        x = float(v[lo]) if w == 0.0 else float(v[lo] + w * (v[hi] - v[lo]))
        out[key] = finite_or_none(x)
    return out


def controller_summary(result: BatchResult) -> dict[str, Any]:
    """Summary of one controller's runs (see the module docstring)."""
    n = result.n_runs
    met = int(result.met_tf.sum())
    lo, hi = wilson_interval(met, n)
    iae_total = result.iae.sum(axis=1)
    return {
        "mode": result.mode,
        "n_runs": n,
        "n_met_tf": met,
        "fraction_met_tf": met / n,
        "fraction_met_tf_ci95": [lo, hi],
        "n_diverged": int(result.diverged.sum()),
        "iae_total": quantiles(iae_total),
        "iae_joint1": quantiles(result.iae[:, 0]),
        "iae_joint2": quantiles(result.iae[:, 1]),
        "iae_after_tf_total": quantiles(result.iae_after_tf.sum(axis=1)),
        "max_e1_after_tf": quantiles(result.max_e1_after_tf.max(axis=1)),
        "settle_time": quantiles(result.settle_time),
        "n_never_settled": int(np.isnan(result.settle_time).sum()),
        "peak_tau": quantiles(result.peak_tau.max(axis=1)),
    }


def summarise(
    results: Mapping[str, BatchResult],
    spec: Mapping[str, Any],
    extra: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """The whole summary: units, the spec, per-controller summaries (and ``extra`` info)."""
    first = next(iter(results.values()))
    out: dict[str, Any] = {
        "units": {
            "iae": "rad s",
            "max_e1_after_tf": "rad",
            "settle_time": "s",
            "peak_tau": "N m",
            "tf": "s",
            "tol": "rad",
        },
        "criterion": "met_tf: no divergence and |e1_j| < tol for j = 1, 2 at every control "
        "sample t >= t0 + tf",
        "tf": first.tf,
        "tol": first.tol,
        "spec": dict(spec),
        "controllers": {mode: controller_summary(r) for mode, r in results.items()},
    }
    if extra:
        out.update(extra)
    return out
