"""Fixed-step RK4: the 2-link kernel equals the generic path, and the method is 4th order."""

from __future__ import annotations

import numpy as np
import pytest

from tvsmc_ros.core.disturbance import Disturbance
from tvsmc_ros.core.integrators import rk4_generic, rk4_two_link
from tvsmc_ros.core.models import TwoLinkArm

X0 = np.array([1.0, 1.5, 0.0, -2.0])


def _generic(
    arm: TwoLinkArm, scale: float, x0: np.ndarray, t_ns: int, dt_ns: int, n: int, tau: np.ndarray
) -> np.ndarray:
    dist = Disturbance(enabled=True, scale=scale)
    q, dq = rk4_generic(
        arm.forward_dynamics, dist, x0[:2].copy(), x0[2:].copy(), t_ns, dt_ns, n, tau
    )
    return np.concatenate([q, dq])


@pytest.mark.parametrize("form", ["printed", "physical"])
@pytest.mark.parametrize("scale", [0.0, 1.0, 3.0])
def test_generic_path_agrees_with_the_two_link_kernel(form: str, scale: float) -> None:
    arm = TwoLinkArm.true_plant(form)
    tau = np.array([12.0, -7.5])
    fast = rk4_two_link(arm.packed, scale, X0, 123_000_000, 100_000, 500, tau[0], tau[1])
    slow = _generic(arm, scale, X0, 123_000_000, 100_000, 500, tau)
    np.testing.assert_allclose(fast, slow, rtol=0, atol=1e-12)
    # they perform the same operations in the same order: in fact bit-identical
    assert np.array_equal(fast, slow)


def test_zero_substeps_is_the_identity_and_input_is_not_modified() -> None:
    arm = TwoLinkArm.true_plant()
    x = X0.copy()
    out = rk4_two_link(arm.packed, 1.0, x, 0, 100_000, 0, 1.0, 1.0)
    assert np.array_equal(out, X0) and out is not x
    rk4_two_link(arm.packed, 1.0, x, 0, 100_000, 10, 1.0, 1.0)
    assert np.array_equal(x, X0)


def _solve(arm: TwoLinkArm, dt_ns: int, horizon_ns: int) -> np.ndarray:
    return rk4_two_link(arm.packed, 0.0, X0, 0, dt_ns, horizon_ns // dt_ns, 5.0, -3.0)


def test_rk4_is_fourth_order() -> None:
    # smooth case (no disturbance): halving the step divides the error by ~16
    arm = TwoLinkArm.true_plant()
    horizon = 400_000_000  # 0.4 s
    exact = _solve(arm, 250_000, horizon)  # 0.25 ms reference, error ~1e-13
    errs = [
        np.abs(_solve(arm, dt, horizon) - exact).max() for dt in (8_000_000, 4_000_000, 2_000_000)
    ]
    ratios = [errs[0] / errs[1], errs[1] / errs[2]]
    for r in ratios:
        assert 15.0 < r < 17.0, (errs, ratios)  # measured 16.05, 16.03


def test_disturbance_enters_at_the_stage_times() -> None:
    # the disturbance is sampled at each substep's RK4 stage times t, t + h/2, t + h
    arm = TwoLinkArm.true_plant()
    seen: list[float] = []

    def dist(t: float) -> np.ndarray:
        seen.append(t)
        return Disturbance(scale=1.0)(t)

    rk4_generic(arm.forward_dynamics, dist, X0[:2], X0[2:], 1_000_000, 100_000, 2, np.zeros(2))
    expect = [1e-3, 1.05e-3, 1.1e-3, 1.1e-3, 1.15e-3, 1.2e-3]
    assert sorted(seen) == pytest.approx(expect, abs=1e-15)
