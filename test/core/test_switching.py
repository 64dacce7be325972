"""Switching functions sign(s) and fsat(s) (eq 73), per component."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tvsmc_ros.core.switching import SWITCHING_CODES, SWITCHING_FUNCTIONS, switch

finite = st.floats(allow_nan=False, allow_infinity=False)
SIGN, FSAT = SWITCHING_CODES["sign"], SWITCHING_CODES["fsat"]


def test_names_and_codes() -> None:
    assert SWITCHING_FUNCTIONS == ("sign", "fsat")
    assert set(SWITCHING_CODES) == set(SWITCHING_FUNCTIONS)


def test_sign() -> None:
    assert switch(3.0, SIGN, 0.1, 0.7) == 1.0
    assert switch(-1e-300, SIGN, 0.1, 0.7) == -1.0
    assert switch(0.0, SIGN, 0.1, 0.7) == 0.0


def test_fsat_values() -> None:
    eps, rho = 0.1, 0.7
    assert switch(0.2, FSAT, eps, rho) == 1.0
    assert switch(-0.2, FSAT, eps, rho) == -1.0
    assert switch(0.05, FSAT, eps, rho) == pytest.approx(0.5**0.7)
    assert switch(-0.05, FSAT, eps, rho) == pytest.approx(-(0.5**0.7))
    assert switch(0.0, FSAT, eps, rho) == 0.0
    assert switch(eps, FSAT, eps, rho) == 1.0  # continuous at |s| = ε


@settings(max_examples=300, deadline=None)
@given(finite, st.sampled_from([SIGN, FSAT]), st.floats(1e-6, 10.0), st.floats(0.01, 0.99))
def test_bounded_odd_and_sign_preserving(s: float, code: int, eps: float, rho: float) -> None:
    v = switch(s, code, eps, rho)
    assert -1.0 <= v <= 1.0
    assert switch(-s, code, eps, rho) == -v
    assert v == 0.0 or math.copysign(1.0, v) == math.copysign(1.0, s)
    if s != 0.0 and abs(s) > eps:
        assert abs(v) == 1.0


@settings(max_examples=200, deadline=None)
@given(st.floats(0.0, 1.0), st.floats(0.0, 1.0), st.floats(1e-3, 1.0), st.floats(0.05, 0.95))
def test_fsat_is_monotone(a: float, b: float, eps: float, rho: float) -> None:
    lo, hi = min(a, b), max(a, b)
    assert switch(lo, FSAT, eps, rho) <= switch(hi, FSAT, eps, rho)
