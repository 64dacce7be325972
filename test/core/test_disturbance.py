"""The eq 77 disturbance, its switch and its scale."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tvsmc_ros.core.disturbance import Disturbance, eq77


@pytest.mark.parametrize("t", [0.0, 0.0025, 0.3, 1.0, 7.77])
def test_eq77(t: float) -> None:
    hf = 0.5 * math.sin(200 * math.pi * t)
    expect = [2 * math.sin(t) + hf, math.cos(2 * t) + hf]
    np.testing.assert_allclose(Disturbance()(t), expect, rtol=1e-14, atol=1e-15)
    np.testing.assert_allclose(
        Disturbance(scale=2.5)(t), 2.5 * np.array(expect), rtol=1e-14, atol=1e-15
    )
    assert eq77(t, 1.0) == tuple(Disturbance()(t))


def test_off_and_zero_scale() -> None:
    assert Disturbance(enabled=False, scale=3.0).effective_scale == 0.0
    assert not Disturbance(enabled=False)(0.3).any()
    assert not Disturbance(scale=0.0)(0.3).any()
    assert Disturbance(scale=2).effective_scale == 2.0


def test_the_100_hz_component_is_resolved_at_the_default_plant_step() -> None:
    # 100 samples per period at 1e-4 s: the high-frequency term has zero mean over a period
    t = np.arange(100) * 1e-4
    hf = np.array([Disturbance()(x)[0] - 2 * math.sin(x) for x in t])
    assert abs(hf.mean()) < 1e-12 and hf.max() == pytest.approx(0.5, abs=1e-3)
