"""Sweep summary: counts, Wilson interval, quantiles with diverged runs, valid JSON."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from tvsmc_ros.core.batch import BatchResult
from tvsmc_ros.sweep.summary import controller_summary, quantiles, summarise, wilson_interval


def _result(iae: list[float], max_after: list[float], diverged: list[bool]) -> BatchResult:
    R = len(iae)
    a = np.array(iae)
    return BatchResult(
        mode="rtvsmc",
        tf=1.0,
        tol=0.01,
        iae=np.stack([a, 2 * a], axis=1),
        iae_after_tf=np.stack([a, a], axis=1) / 10,
        isv=np.ones((R, 2)),
        max_e1_after_tf=np.stack([np.array(max_after)] * 2, axis=1),
        settle_time=np.where(diverged, np.nan, 0.5),
        peak_tau=np.full((R, 2), 50.0),
        e1_final=np.zeros((R, 2)),
        diverged=np.array(diverged),
        diverged_at=np.where(diverged, 0.1, np.nan),
    )


def test_counts_and_fraction() -> None:
    r = _result(
        [1.0, 2.0, 3.0, math.inf], [0.001, 0.02, 0.005, math.inf], [False, False, False, True]
    )
    s = controller_summary(r)
    assert s["n_runs"] == 4 and s["n_met_tf"] == 2 and s["fraction_met_tf"] == 0.5
    assert s["n_diverged"] == 1 and s["n_never_settled"] == 1
    assert s["iae_total"]["q0"] == 3.0 and s["iae_total"]["q100"] is None  # 3 × 1.0; inf
    assert s["iae_joint2"]["q50"] == pytest.approx(5.0)  # median of 2, 4, 6, inf
    assert s["iae_after_tf_total"]["q0"] == pytest.approx(0.2)
    lo, hi = s["fraction_met_tf_ci95"]
    assert lo < 0.5 < hi


def test_wilson_interval_known_values() -> None:
    lo, hi = wilson_interval(50, 100)
    assert lo == pytest.approx(0.4038, abs=1e-4) and hi == pytest.approx(0.5962, abs=1e-4)
    lo, hi = wilson_interval(100, 100)
    assert hi == 1.0 and lo == pytest.approx(0.9630, abs=1e-4)
    assert all(math.isnan(x) for x in wilson_interval(0, 0))


def test_quantiles_drop_nan_and_keep_inf_as_null() -> None:
    q = quantiles(np.array([np.nan, 1.0, 3.0, np.inf]))
    assert q["q0"] == 1.0 and q["q50"] == 3.0 and q["q100"] is None
    assert all(v is None for v in quantiles(np.array([np.nan])).values())


def test_summary_is_strict_json() -> None:
    r = _result([1.0, math.inf], [0.001, math.inf], [False, True])
    s = summarise({"rtvsmc": r}, {"n_runs": 2}, {"execution": {"dask": False}})
    text = json.dumps(s, allow_nan=False)  # raises on inf/NaN
    back = json.loads(text)
    assert back["controllers"]["rtvsmc"]["n_met_tf"] == 1
    assert back["units"]["iae"] == "rad s" and back["execution"] == {"dask": False}


def test_quantiles_equal_numpy_on_finite_data() -> None:
    x = np.random.default_rng(0).random(37)
    q = quantiles(x)
    for key, p in (
        ("q0", 0.0),
        ("q5", 0.05),
        ("q25", 0.25),
        ("q50", 0.5),
        ("q95", 0.95),
        ("q100", 1.0),
    ):
        assert q[key] == pytest.approx(float(np.quantile(x, p)), rel=1e-14)
