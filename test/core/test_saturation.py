"""Actuator saturation Γ(τ) (Remark 12): |Γ(τ)| <= τmax for every form and every finite τ."""

from __future__ import annotations

import math

import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from tvsmc_ros.core.saturation import SATURATION_CODES, SATURATION_FORMS, saturate

huge = st.floats(allow_nan=False, allow_infinity=False)  # up to ±1.8e308
limits = st.floats(1e-3, 1e6)
BOUNDED = ("smooth", "tanh", "clip")


def test_forms() -> None:
    assert SATURATION_FORMS == ("smooth", "tanh", "clip", "none")
    assert set(SATURATION_CODES) == set(SATURATION_FORMS)


@settings(max_examples=500, deadline=None)
@given(huge, limits, st.sampled_from(BOUNDED))
@example(1.0349438113231939e26, 15.0, "smooth")  # the unclamped formula gave 15 (1 + 2^-52)
def test_never_exceeds_tau_max(tau: float, tau_max: float, form: str) -> None:
    out = saturate(tau, SATURATION_CODES[form], tau_max)
    assert math.isfinite(out)
    assert abs(out) <= tau_max
    assert out == 0.0 or math.copysign(1.0, out) == math.copysign(1.0, tau)


@pytest.mark.parametrize("form", BOUNDED)
@pytest.mark.parametrize("tau", [1e300, 1.7e308, -1.7e308, 5e306, -1e301])
def test_extreme_torques(form: str, tau: float) -> None:
    # τmax τ overflows for |τ| > 3.6e306 (τmax = 50): the smooth form used to return NaN there
    out = saturate(tau, SATURATION_CODES[form], 50.0)
    assert out == math.copysign(50.0, tau)


@settings(max_examples=300, deadline=None)
@given(st.floats(-1e6, 1e6), limits)
def test_smooth_is_strictly_inside_for_moderate_torques(tau: float, tau_max: float) -> None:
    out = saturate(tau, SATURATION_CODES["smooth"], tau_max)
    assert out == pytest.approx(tau_max * tau / (abs(tau) + tau_max))
    if abs(tau) < 1e3 * tau_max:
        assert abs(out) < tau_max


def test_values() -> None:
    assert saturate(50.0, SATURATION_CODES["smooth"], 50.0) == 25.0
    assert saturate(-50.0, SATURATION_CODES["tanh"], 50.0) == pytest.approx(-50 * math.tanh(1))
    assert saturate(60.0, SATURATION_CODES["clip"], 50.0) == 50.0
    assert saturate(-60.0, SATURATION_CODES["clip"], 50.0) == -50.0
    assert saturate(30.0, SATURATION_CODES["clip"], 50.0) == 30.0
    assert saturate(1e9, SATURATION_CODES["none"], 50.0) == 1e9


@settings(max_examples=200, deadline=None)
@given(st.floats(-1e3, 1e3), st.floats(-1e3, 1e3), st.sampled_from(BOUNDED))
def test_monotone(a: float, b: float, form: str) -> None:
    lo, hi = min(a, b), max(a, b)
    code = SATURATION_CODES[form]
    assert saturate(lo, code, 50.0) <= saturate(hi, code, 50.0)


def test_near_identity_for_small_torques() -> None:
    # tanh and clip leave small torques (almost) unchanged; smooth halves τ at τ = τmax
    assert saturate(0.5, SATURATION_CODES["tanh"], 50.0) == pytest.approx(0.5, rel=1e-4)
    assert saturate(0.5, SATURATION_CODES["smooth"], 50.0) == pytest.approx(0.5 / 1.01)
