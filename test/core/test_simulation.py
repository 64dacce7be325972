"""Offline closed loop: Theorem 1 in the ideal case, prescribed-time convergence in the paper
scenario, and the compiled fast path bit-identical to the generic loop and to the stored
reference of the original (unoptimised) core."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from core.data.make_reference import CASES, digest, run_case

from tvsmc_ros.core.controllers import build_controller
from tvsmc_ros.core.simulation import (
    SimResult,
    fast_path_applies,
    ideal_scenario,
    paper_scenario,
    run,
    simulate,
)
from tvsmc_ros.core.trajectories import PaperReference

REFERENCE = json.loads((Path(__file__).parent / "data" / "sim_reference.json").read_text())
FIELDS = (
    "q",
    "dq",
    "qd",
    "dqd",
    "ddqd",
    "e1",
    "e2",
    "s",
    "z",
    "tau_unsat",
    "tau_cmd",
    "tau_applied",
    "saturated",
    "t",
    "q_final",
    "dq_final",
)


def _same(a: SimResult, b: SimResult) -> None:
    for name in FIELDS:
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    assert list(a.scalars) == list(b.scalars)
    for name in a.scalars:
        assert np.array_equal(a.scalars[name], b.scalars[name], equal_nan=True), name
    assert a.mode == b.mode


# ----------------------------------------------------------------- stored reference, paths
@pytest.mark.parametrize("name", sorted(CASES))
@pytest.mark.parametrize("fast", [False, True])
def test_bit_identical_to_the_stored_reference_of_the_original_core(name: str, fast: bool) -> None:
    # sim_reference.json was computed by the lead's core before the performance work
    got = digest(run_case(name, fast=fast))
    assert got == REFERENCE[name]


@pytest.mark.parametrize("mode", ["rtvsmc", "atvsmc"])
def test_fast_loop_equals_generic_loop_including_controller_state(mode: str) -> None:
    sc = paper_scenario(duration=0.3)
    cfg = {"lambda_gains": [1.0, 0.5, 0.2]}
    a = build_controller(mode, sc.nominal_model(), cfg)
    b = build_controller(mode, sc.nominal_model(), cfg)
    assert fast_path_applies(sc, a)
    _same(simulate(sc, a, fast=True), simulate(sc, b, fast=False))
    # a second run continues the armed controllers (t0 = 0 from the first run, no re-arm)
    _same(simulate(sc, a, fast=True), simulate(sc, b, fast=False))
    for attr in ("A", "d_hat", "_rate"):
        assert np.array_equal(getattr(a, attr), getattr(b, attr)), attr
    assert (a.t0, a._t_prev, a._rearm_pending) == (b.t0, b._t_prev, b._rearm_pending)
    # a pending re-arm is honoured by both loops
    a.request_rearm()
    b.request_rearm()
    _same(simulate(sc, a, fast=True), simulate(sc, b, fast=False))
    assert a.t0 == b.t0 == 0.0 and not a._rearm_pending


def test_fast_path_only_for_built_in_controllers_on_the_two_link_model() -> None:
    from core.toymodels import GenericTwoLink

    sc = paper_scenario(duration=0.01)
    assert fast_path_applies(sc, build_controller("rtvsmc", sc.nominal_model()))
    generic = build_controller("rtvsmc", GenericTwoLink())
    assert not fast_path_applies(sc, generic)
    res = simulate(sc, generic, fast=True)  # silently the generic loop
    assert res.e1.shape == (10, 2)


class _NaNAfter(PaperReference):
    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        q, dq, ddq = super().sample(t)
        if t >= 0.0055:
            q = q * math.nan
        return q, dq, ddq


class _HugeAcceleration(PaperReference):
    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        q, dq, _ = super().sample(t)
        return q, dq, np.array([1e308, 0.0]) if t > 0.003 else np.zeros(2)


@pytest.mark.filterwarnings("ignore:overflow encountered:RuntimeWarning")  # plain-Python run
@pytest.mark.parametrize("fast", [False, True])
def test_both_loops_raise_like_step(fast: bool) -> None:
    sc = paper_scenario(duration=0.02, reference=_NaNAfter())
    c = build_controller("atvsmc", sc.nominal_model())
    with pytest.raises(ValueError, match="non-finite controller input"):
        simulate(sc, c, fast=fast)
    assert c._t_prev == pytest.approx(0.005)  # state as step() left it before the bad sample
    sc = paper_scenario(duration=0.02, reference=_HugeAcceleration())
    c = build_controller("rtvsmc", sc.nominal_model(), {"saturation": "none"})
    with pytest.raises(FloatingPointError, match="non-finite torque"):
        simulate(sc, c, fast=fast)


def test_result_layout() -> None:
    res = run("atvsmc", paper_scenario(duration=0.05))
    assert res.t.shape == (50,) and res.e1.shape == (50, 2) and res.saturated.dtype == bool
    assert np.array_equal(res.t, np.arange(50) * 1_000_000 / 1e9)  # integer-ns grid
    assert list(res.scalars) == ["tf", "tau_max", "delta", "d0", "d1", "d2", "t_manoeuvre"]
    np.testing.assert_array_equal(res.e1, res.q - res.qd)
    np.testing.assert_array_equal(res.scalars["t_manoeuvre"], res.t)
    assert res.mode == "atvsmc" and res.q_final.shape == (2,)
    assert np.all(np.abs(res.tau_applied) <= 50.0)


# -------------------------------------------------------------------- Theorem 1 (ideal case)
def _analytic_e1(
    t: np.ndarray, e10: float, e20: float, n: float, p: float, tf: float
) -> np.ndarray:
    """Eqs 11-12 with A from eq 14 (general form, A = e2(0) + n e1(0)/tf)."""
    A = e20 + n * e10 / tf
    C = e10 / tf**n + A * tf ** (1 - n) / (p - n + 1)
    T = tf - t
    return C * T**n - A * T ** (p + 1) / (tf**p * (p - n + 1))


def _ideal_error(
    h: float,
    tf: float,
    q0: tuple[float, float],
    dq0: tuple[float, float],
    n: float = 5.0,
    p: float = 5.0,
) -> float:
    sc = ideal_scenario(duration=tf, control_period=h, plant_step=h / 2, q0=q0, dq0=dq0)
    cfg = {"saturation": "none", "d_bounds": [0.0, 0.0, 0.0], "tf": tf, "n": n, "p": p}
    res = run("rtvsmc", sc, cfg)
    delta = 0.01
    m = res.t <= tf - delta + 1e-12
    ana = np.stack(
        [_analytic_e1(res.t[m], res.e1[0, i], res.e2[0, i], n, p, tf) for i in range(2)], axis=1
    )
    return float(np.abs(res.e1[m] - ana).max())


#: The zero-order-hold error bound of the ideal case [rad per s of control period]. Measured:
#: 0.053 h (paper initial state, tf = 1, h = 1-2 ms); the bound leaves a factor ~2 margin.
ZOH_BOUND = 0.1


@pytest.mark.parametrize(
    ("tf", "q0", "dq0", "n", "p"),
    [
        (1.0, (1.0, 1.5), (0.0, -2.0), 5.0, 5.0),  # the paper's initial state: e2(0) = 0
        (0.8, (0.7, 1.9), (0.5, -1.0), 3.0, 4.0),
    ],  # e2(0) != 0: A in its general form
)
def test_ideal_case_matches_the_analytic_solution_to_first_order_in_h(
    tf: float, q0: tuple[float, float], dq0: tuple[float, float], n: float, p: float
) -> None:
    errs = [_ideal_error(h, tf, q0, dq0, n, p) for h in (2e-3, 1e-3)]
    for h, err in zip((2e-3, 1e-3), errs, strict=True):
        assert err < ZOH_BOUND * h, (h, err)
    ratio = errs[0] / errs[1]
    assert 1.8 < ratio < 2.2, (errs, ratio)  # O(h): halving h halves the error


def test_analytic_solution_satisfies_the_surface_equation() -> None:
    # ė1 + n e1/(tf - t) = A ((tf - t)/tf)^p with e1(0) and e2(0) as given (guards the helper)
    n, p, tf, e10, e20 = 3.0, 4.0, 0.8, 0.3, 0.5
    A = e20 + n * e10 / tf
    t = np.linspace(0.0, 0.7, 8)
    h = 1e-6
    de1 = (_analytic_e1(t + h, e10, e20, n, p, tf) - _analytic_e1(t - h, e10, e20, n, p, tf)) / (
        2 * h
    )
    lhs = de1 + n * _analytic_e1(t, e10, e20, n, p, tf) / (tf - t)
    np.testing.assert_allclose(lhs, A * ((tf - t) / tf) ** p, atol=1e-7)
    assert _analytic_e1(np.array([0.0]), e10, e20, n, p, tf)[0] == pytest.approx(e10)
    assert de1[0] == pytest.approx(e20, abs=1e-6)


# --------------------------------------------------- paper scenario: convergence and after
@pytest.mark.parametrize("mode", ["rtvsmc", "atvsmc"])
@pytest.mark.parametrize("tf", [1.0, 2.0, 3.0])
def test_errors_reach_zero_by_tf_and_stay_there(mode: str, tf: float) -> None:
    sc = paper_scenario(duration=3 * tf + 2.0)  # +20 % plant, eq 77, printed gravity
    res = run(mode, sc, {"tf": tf})
    for name in ("q", "dq", "e1", "e2", "s", "z", "tau_unsat", "tau_cmd", "tau_applied"):
        assert np.all(np.isfinite(getattr(res, name))), name
    after = np.abs(res.e1[res.t >= tf])
    assert after.max() < 1e-3, after.max()  # measured 4e-5 (RTVSMC), 1.6e-4 (ATVSMC)
    before = np.abs(res.e1[res.t < 0.5 * tf]).max()
    assert before > 0.1  # the run starts far from the reference (not a vacuous check)
    assert np.all(np.abs(res.tau_applied) <= 50.0)
