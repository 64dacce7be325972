"""Metrics against hand-computed values on small cases (tvsmc_ros.core.metrics)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tvsmc_ros.core.metrics import MetricsError, compute_metrics


def _m(t, e1, tau, **kw):
    kw.setdefault("tf", 1.0)
    kw.setdefault("tau_max", 50.0)
    arrays = (np.asarray(x, dtype=float) for x in (t, e1, tau))
    return compute_metrics(*arrays, **kw)


def test_iae_exact_for_piecewise_linear_with_zero_crossings() -> None:
    # |e| of a line from 1 to -1 over 1 s has area 0.5; two such segments -> 1.0
    m = _m([0, 1, 2], [[1.0], [-1.0], [1.0]], [[0.0], [0.0], [0.0]])
    assert m.iae == pytest.approx((1.0,), abs=1e-15)


def test_iae_window_interpolates_edges() -> None:
    t = [0.0, 1.0, 3.0]
    e = [[0.0, 0.0], [2.0, -4.0], [2.0, -4.0]]
    full = _m(t, e, np.zeros((3, 2)))
    assert full.iae == pytest.approx((5.0, 10.0))
    part = _m(t, e, np.zeros((3, 2)), window=(0.5, 2.0))
    # 0.5..1: mean of 1 and 2 over 0.5 s = 0.75; 1..2: 2 -> 2.75 (and twice for joint 2)
    assert part.iae == pytest.approx((2.75, 5.5))
    assert part.window == (0.5, 2.0)
    assert part.n_samples == 1


def test_isv_is_exact_zero_order_hold() -> None:
    t = [0.0, 1.0, 3.0]
    tau = [[1.0], [2.0], [100.0]]  # the last value holds after the data: never integrated
    assert _m(t, np.zeros((3, 1)), tau).isv == pytest.approx((9.0,))
    assert _m(t, np.zeros((3, 1)), tau, window=(0.5, 2.0)).isv == pytest.approx((4.5,))


def test_settle_times_per_threshold_from_t0() -> None:
    t = np.arange(6.0) + 10.0
    e = [[1.0], [0.5], [0.005], [0.02], [0.001], [0.0001]]
    m = _m(t, e, np.zeros((6, 1)), t0=10.0, thresholds=(1e-2, 1e-3, 1e-5))
    assert m.settle_time[1e-2] == (4.0,)
    assert m.settle_time[1e-3] == (5.0,)  # 0.001 is not below 1e-3
    assert math.isnan(m.settle_time[1e-5][0])  # last sample still above


def test_settle_time_when_always_below_is_window_start() -> None:
    m = _m([0.0, 1.0, 2.0], [[1e-4], [1e-4], [1e-4]], np.zeros((3, 1)), window=(1.0, 2.0))
    assert m.settle_time[1e-2] == (1.0,)


def test_error_at_and_after_tf() -> None:
    t = np.linspace(0.0, 2.0, 21)
    e = np.column_stack((np.where(t > 1.5, 0.3, -0.1), -t))
    m = _m(t, e, np.zeros_like(e), tf=1.04)  # nearest sample to 1.04 is t = 1.0
    assert m.e1_at_tf == pytest.approx((0.1, 1.0))
    assert m.max_e1_after_tf == pytest.approx((0.3, 2.0))
    late = _m(t, e, np.zeros_like(e), tf=5.0)
    assert all(math.isnan(x) for x in late.e1_at_tf + late.max_e1_after_tf)


def test_peak_saturation_and_chattering() -> None:
    t = [0.0, 1.0, 2.0, 3.0]
    tau = [[0.0], [50.0 * (1 - 1e-12)], [-50.0], [10.0]]
    m = _m(t, np.zeros((4, 1)), tau)
    assert m.peak_tau == pytest.approx((50.0,))
    assert m.saturated_fraction == pytest.approx((0.5,))
    assert m.chattering_index == pytest.approx(((50 + 100 + 60) / 3.0,), rel=1e-9)
    flagged = _m(t, np.zeros((4, 1)), tau, saturated=[1, 0, 0, 0])
    assert flagged.saturated_fraction == (0.25,)


def test_per_joint_reductions_match_a_sample_by_sample_reference() -> None:
    """max after tf, peak and saturated fraction are per joint (a NaN in one joint stays in
    it); the sample at exactly t0 + tf counts as after tf."""
    rng = np.random.default_rng(7)
    t = np.arange(400) * 0.01
    e = rng.normal(size=(400, 3))
    tau = rng.normal(scale=40.0, size=(400, 3))
    e[350, 1] = np.nan
    tau[20, 2] = np.nan
    flags = (rng.random((400, 3)) < 0.3).astype(float)
    m = _m(t, e, tau, tf=3.0, t0=0.5, saturated=flags)  # t0 + tf = 3.5 = t[350]
    for j in range(3):
        after = [abs(e[k, j]) for k in range(400) if t[k] >= 3.5]
        want_after = math.nan if any(map(math.isnan, after)) else max(after)
        peak = [abs(x) for x in tau[:, j]]
        want_peak = math.nan if any(map(math.isnan, peak)) else max(peak)
        for got, want in ((m.max_e1_after_tf[j], want_after), (m.peak_tau[j], want_peak)):
            assert got == want or (math.isnan(got) and math.isnan(want)), (j, got, want)
        assert m.saturated_fraction[j] == sum(flags[:, j] != 0) / 400
    assert math.isnan(m.max_e1_after_tf[1]) and math.isnan(m.peak_tau[2])
    assert not math.isnan(m.max_e1_after_tf[2]) and not math.isnan(m.peak_tau[1])


def test_to_dict_is_json_safe() -> None:
    m = _m([0.0, 1.0], [[1.0], [1.0]], [[0.0], [0.0]], tf=5.0)
    d = m.to_dict()
    text = json.dumps(d, allow_nan=False)
    assert d["e1_at_tf"] == [None]
    assert set(d["settle_time"]) == {"0.01", "0.001"}
    assert json.loads(text)["window"] == [0.0, 1.0]


@pytest.mark.parametrize(
    ("t", "e1", "kw", "match"),
    [
        ([0.0], [[0.0]], {}, "at least 2"),
        ([0.0, np.nan], [[0.0], [0.0]], {}, "finite"),
        ([0.0, 0.0], [[0.0], [0.0]], {}, "strictly increasing"),
        ([1.0, 0.0], [[0.0], [0.0]], {}, "strictly increasing"),
        ([0.0, 1.0], [[0.0], [0.0], [0.0]], {}, "shape"),
        ([0.0, 1.0], [[0.0], [0.0]], {"window": (0.5, 2.0)}, "outside"),
        ([0.0, 1.0], [[0.0], [0.0]], {"window": (0.6, 0.5)}, "t_start < t_end"),
        ([0.0, 1.0], [[0.0], [0.0]], {"tf": 0.0}, "tf"),
        ([0.0, 1.0], [[0.0], [0.0]], {"tau_max": math.inf}, "tau_max"),
    ],
)
def test_invalid_inputs_are_refused(t, e1, kw, match) -> None:
    with pytest.raises(MetricsError, match=match):
        _m(t, e1, np.zeros((len(e1), 1)), **kw)


def test_tau_shape_must_match_e1() -> None:
    with pytest.raises(MetricsError, match="differs"):
        _m([0.0, 1.0], np.zeros((2, 2)), np.zeros((2, 1)))


@settings(max_examples=60, deadline=None)
@given(
    values=st.lists(st.floats(-5, 5), min_size=3, max_size=30),
    split=st.floats(0.05, 0.95),
)
def test_integrals_are_additive_over_windows(values: list[float], split: float) -> None:
    t = np.arange(len(values), dtype=float) * 0.1
    e = np.asarray(values)[:, None]
    mid = t[-1] * split
    whole = _m(t, e, e)
    left, right = _m(t, e, e, window=(0.0, mid)), _m(t, e, e, window=(mid, t[-1]))
    assert whole.iae[0] == pytest.approx(left.iae[0] + right.iae[0], rel=1e-9, abs=1e-12)
    assert whole.isv[0] == pytest.approx(left.isv[0] + right.isv[0], rel=1e-9, abs=1e-12)
    # the exact |linear| integral never exceeds the trapezoid of |e| and is >= |trapezoid of e|
    trap_abs = float(np.sum(0.5 * (np.abs(e[1:]) + np.abs(e[:-1])) * 0.1))
    trap = abs(float(np.sum(0.5 * (e[1:] + e[:-1]) * 0.1)))
    assert trap - 1e-12 <= whole.iae[0] <= trap_abs + 1e-12


@pytest.mark.parametrize(
    ("t", "x"),
    [
        (np.arange(10) * 0.1, 0.45),  # a tie between two samples: the first, as argmin
        (np.arange(10) * 0.1, 0.3),
        (np.arange(10) * 0.1, 0.0),
        (np.arange(10) * 0.1, 0.9),
        (1e9 + np.arange(50) * 2.0**-23, 1e9 + 7.3 * 2.0**-23),  # spacing of a few ulps
        (np.nextafter(1.0, 2.0, dtype=float) ** np.arange(30), 1.0),
    ],
)
def test_error_at_tf_is_at_argmins_sample(t: np.ndarray, x: float) -> None:
    """e1(tf) is taken at the first sample of least |t - (t0 + tf)|, np.argmin's choice,
    which the metrics find from a searchsorted neighbourhood."""
    e = np.arange(t.size, dtype=float)[:, None] + 1.0
    t0 = float(t[0]) - 1.0
    tf = x - t0
    m = _m(t, e, np.zeros_like(e), t0=t0, tf=tf)
    assert m.e1_at_tf == (float(e[int(np.argmin(np.abs(t - (t0 + tf)))), 0]),)


def test_strided_and_contiguous_inputs_give_the_same_metrics() -> None:
    """The bag analysis passes strided views of its columns (rows of a [field x joint]
    array); the per-joint passes copy each column, so the layout changes no value."""
    rng = np.random.default_rng(3)
    t = np.cumsum(rng.random(500) + 1e-3)
    block = rng.normal(size=(500, 3, 2))
    block[rng.random((500, 3, 2)) < 0.1] = 0.0
    block[:, 2] = block[:, 2] > 0.5
    kw = {"tf": 3.0, "t0": float(t[10]), "window": (float(t[5]) + 1e-3, float(t[-3]) - 1e-3)}
    views = _m(t, block[:, 0], block[:, 1], saturated=block[:, 2], **kw)
    copies = _m(
        t, block[:, 0].copy(), np.asfortranarray(block[:, 1]), saturated=block[:, 2].copy(), **kw
    )
    assert views == copies
