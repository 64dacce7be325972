"""The time-varying surface (eqs 8-9, 14) and its regularised horizon T = max(tf - t, δ)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tvsmc_ros.core.sliding_surface import (
    forcing_coefficient,
    forcing_profile,
    regularised_horizon,
)


def test_horizon_before_and_after_tf_minus_delta() -> None:
    assert regularised_horizon(0.0, 1.0, 0.01) == (1.0, 1.0)
    assert regularised_horizon(0.5, 1.0, 0.01) == (0.5, 1.0)
    T, chi = regularised_horizon(0.995, 1.0, 0.01)
    assert (T, chi) == (0.01, 0.0)
    for t in (1.0 - 1e-12, 1.0, 1.0 + 1e-12, 5.0, 1e9):
        assert regularised_horizon(t, 1.0, 0.01) == (0.01, 0.0)


@settings(max_examples=200, deadline=None)
@given(st.floats(-10.0, 1e6), st.floats(1e-3, 10.0), st.floats(1e-6, 1.0))
def test_horizon_never_below_delta(t_rel: float, tf: float, delta: float) -> None:
    T, chi = regularised_horizon(t_rel, tf, delta)
    assert T >= delta > 0.0
    assert chi in (0.0, 1.0)
    assert (chi == 1.0) == (tf - t_rel > delta)
    assert math.isfinite(1.0 / (T * T))


def test_printed_gain_is_negative_after_tf_and_ours_is_not() -> None:
    # the reason for the regularisation: the printed surface gain n/(tf - t) changes sign at tf
    n, tf, delta = 5.0, 1.0, 0.01
    for t in (1.001, 1.5, 3.0):
        printed_gain = n / (tf - t)
        assert printed_gain < 0.0
        T, _ = regularised_horizon(t, tf, delta)
        assert n / T == pytest.approx(n / delta) and n / T > 0.0
    with pytest.raises(ZeroDivisionError):
        _ = n / (tf - 1.0)  # the printed law at t = tf
    # with a negative gain the surface dynamics ė1 = -(n/(tf - t)) e1 grow a residual error
    e1, dt = 1e-6, 1e-4
    for k in range(int(1.0 / dt)):
        t = 1.001 + k * dt
        e1 += dt * (-n / (tf - t)) * e1
    assert e1 > 1e-5


def test_forcing_profile_values() -> None:
    assert forcing_profile(0.0, 1.0, 5.0) == (1.0, -5.0)
    phi, dphi = forcing_profile(0.5, 2.0, 3.0)
    assert phi == pytest.approx(0.75**3) and dphi == pytest.approx(-(3.0 / 2.0) * 0.75**2)
    assert forcing_profile(1.0, 1.0, 5.0) == (0.0, 0.0)
    assert forcing_profile(7.0, 1.0, 5.0) == (0.0, 0.0)
    assert forcing_profile(-1.0, 1.0, 5.0) == (1.0, -5.0)  # before t0: clamped at its t0 value


@pytest.mark.parametrize(("tf", "p"), [(1.0, 5.0), (2.0, 1.0), (0.7, 2.5)])
def test_forcing_profile_derivative_matches_finite_differences(tf: float, p: float) -> None:
    h = 1e-6
    for t in np.linspace(0.01, tf - 0.01, 13):
        fd = (forcing_profile(t + h, tf, p)[0] - forcing_profile(t - h, tf, p)[0]) / (2 * h)
        assert forcing_profile(t, tf, p)[1] == pytest.approx(fd, rel=1e-6, abs=1e-8)


def test_forcing_term_is_continuous_at_tf_for_p_at_least_one() -> None:
    for p in (1.0, 2.0, 5.0):
        phi, _ = forcing_profile(1.0 - 1e-9, 1.0, p)
        assert phi == pytest.approx(0.0, abs=1e-8)


@settings(max_examples=200, deadline=None)
@given(
    st.floats(-10, 10),
    st.floats(-10, 10),
    st.floats(1.01, 10),
    st.floats(0.01, 10),
    st.floats(1e-4, 1.0),
)
def test_coefficient_gives_s_zero_at_t0_exactly(
    e1: float, e2: float, n: float, tf: float, delta: float
) -> None:
    # eq 14 in its general form, A = e2(t0) + n e1(t0)/T(t0): s(t0) == 0.0 bit for bit
    A = forcing_coefficient(e1, e2, n, tf, delta)
    T, _ = regularised_horizon(0.0, tf, delta)
    phi, _ = forcing_profile(0.0, tf, 5.0)
    s0 = e2 + n * e1 / T - A * phi
    assert s0 == 0.0


def test_paper_coefficient() -> None:
    # eq 14 with e2(0) = 0: A = n e1(0)/tf = [4, -5] for e1(0) = [0.8, -1], n = 5, tf = 1
    assert forcing_coefficient(0.8, 0.0, 5.0, 1.0, 0.01) == pytest.approx(4.0)
    assert forcing_coefficient(-1.0, 0.0, 5.0, 1.0, 0.01) == -5.0
    # general form keeps e2(0)
    assert forcing_coefficient(0.0, 2.0, 5.0, 1.0, 0.01) == 2.0
