"""RTVSMC/ATVSMC (Theorems 4-5): the law, arming (eq 14), regularisation, adaptation, n joints."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from core.toymodels import DecoupledMasses, GenericTwoLink
from hypothesis import given, settings
from hypothesis import strategies as st

from tvsmc_ros.core.controllers import ATVSMC, RTVSMC, ControllerOutput, build_controller
from tvsmc_ros.core.controllers.tvsmc import TVSMCConfig, inverse_norm_spd
from tvsmc_ros.core.models import TwoLinkArm
from tvsmc_ros.core.plant import Plant
from tvsmc_ros.core.simulation import paper_scenario, simulate
from tvsmc_ros.core.sliding_surface import forcing_profile, regularised_horizon
from tvsmc_ros.core.switching import SWITCHING_CODES, switch
from tvsmc_ros.core.trajectories import PaperReference, SinusoidReference

MODES = ("rtvsmc", "atvsmc")
vals = st.floats(-3.0, 3.0, allow_nan=False)
Z2 = np.zeros(2)


def _ctrl(mode: str, model: object | None = None, **cfg: object) -> RTVSMC | ATVSMC:
    c = build_controller(mode, model or TwoLinkArm.nominal(), TVSMCConfig(**cfg))  # type: ignore[arg-type]
    assert isinstance(c, (RTVSMC, ATVSMC))
    return c


def _vec(*x: float) -> np.ndarray:
    return np.array(x, dtype=np.float64)


# ------------------------------------------------------------------------- arming, s(t0) = 0
@settings(max_examples=80, deadline=None)
@given(vals, vals, vals, vals, vals, vals, st.sampled_from(MODES), st.floats(0.05, 4.0))
def test_s_is_exactly_zero_at_t0(
    q1: float, q2: float, w1: float, w2: float, r1: float, r2: float, mode: str, tf: float
) -> None:
    c = _ctrl(mode, tf=tf)
    qd, dqd = _vec(r1, r2), _vec(-0.5, 0.7)
    out = c.step(0.0, _vec(q1, q2), _vec(w1, w2), qd, dqd, Z2)
    assert out.t_manoeuvre == 0.0
    assert np.all(out.s == 0.0), out.s  # == 0.0 exactly, including e2(0) != 0
    np.testing.assert_array_equal(out.z, c.A)
    T0 = max(tf, c.config.delta)
    np.testing.assert_allclose(c.A, out.e2 + c.config.n * out.e1 / T0, rtol=1e-15)


@settings(max_examples=40, deadline=None)
@given(vals, vals, vals, vals, st.sampled_from(MODES), st.floats(0.001, 50.0))
def test_s_is_exactly_zero_after_a_rearm(
    q1: float, q2: float, w1: float, w2: float, mode: str, t0: float
) -> None:
    c = _ctrl(mode)
    ref = PaperReference()
    c.step(0.0, _vec(1.0, 1.5), _vec(0.0, -2.0), *ref.sample(0.0))
    c.step(0.001, _vec(1.0, 1.5), _vec(0.0, -2.0), *ref.sample(0.001))
    A_before = c.A.copy()
    c.request_rearm()
    out = c.step(t0, _vec(q1, q2), _vec(w1, w2), *ref.sample(t0))
    assert c.t0 == t0 and out.t_manoeuvre == 0.0
    assert np.all(out.s == 0.0), out.s
    assert not np.array_equal(c.A, A_before)
    later = c.step(t0 + 0.001, _vec(q1, q2), _vec(w1, w2), *ref.sample(t0 + 0.001))
    assert later.t_manoeuvre == pytest.approx(0.001)


def test_first_step_arms_and_paper_coefficients() -> None:
    c = _ctrl("rtvsmc")
    assert not c.armed
    out = c.step(0.0, _vec(1.0, 1.5), _vec(0.0, -2.0), *PaperReference().sample(0.0))
    assert c.armed and c.t0 == 0.0
    np.testing.assert_allclose(out.e1, [0.8, -1.0], atol=1e-15)
    # e2(0) = q̇(0) - q̇d(0) = [0, -2] - [0, -2] = 0, so A = n e1(0)/tf = [4, -5] (section 3.1)
    np.testing.assert_allclose(out.e2, [0.0, 0.0], atol=1e-15)
    np.testing.assert_allclose(c.A, [4.0, -5.0], atol=1e-14)
    c.reset()
    assert not c.armed


# ------------------------------------------------------------------------ the law itself
@settings(max_examples=60, deadline=None)
@given(
    vals,
    vals,
    vals,
    vals,
    st.floats(0.0, 3.0),
    st.sampled_from(MODES),
    st.sampled_from(["sign", "fsat"]),
)
def test_ideal_closed_loop_sliding_dynamics(
    q1: float, q2: float, w1: float, w2: float, t: float, mode: str, sw: str
) -> None:
    # with plant = model and no saturation, q̈ = v and ṡ = -K s - (Δ + η) sw(s) exactly
    model = TwoLinkArm.nominal()
    c = _ctrl(mode, saturation="none", switching=sw)
    ref = PaperReference()
    c.step(0.0, _vec(1.0, 1.5), _vec(0.0, -2.0), *ref.sample(0.0))
    q, dq = _vec(q1, q2), _vec(w1, w2)
    qd, dqd, ddqd = ref.sample(t)
    out = c.step(t, q, dq, qd, dqd, ddqd)
    ddq = model.forward_dynamics(q, dq, out.tau_cmd)
    cfg = c.config
    T, chi = regularised_horizon(t, cfg.tf, cfg.delta)
    _, dphi = forcing_profile(t, cfg.tf, cfg.p)
    e1, e2 = q - qd, dq - dqd
    sdot = (ddq - ddqd) + cfg.n * e2 / T + chi * cfg.n * e1 / T**2 - c.A * dphi
    gain = out.scalars["delta"]
    sw_code = SWITCHING_CODES[sw]
    expected = -cfg.K[0] * out.s - (gain + cfg.eta) * np.array(
        [switch(s, sw_code, cfg.epsilon, cfg.rho) for s in out.s]
    )
    scale = 1.0 + np.abs(out.tau_cmd).max()
    np.testing.assert_allclose(sdot, expected, atol=1e-10 * scale)
    np.testing.assert_allclose(
        out.s, e2 + cfg.n * e1 / T - c.A * forcing_profile(t, cfg.tf, cfg.p)[0], atol=1e-12
    )


def test_rtvsmc_switching_gain_is_eq55() -> None:
    c = _ctrl("rtvsmc")
    q, dq = _vec(0.4, 1.2), _vec(0.5, -1.0)
    out = c.step(0.0, q, dq, Z2, Z2, Z2)
    M0 = TwoLinkArm.nominal().mass_matrix(q)
    minv = np.linalg.norm(np.linalg.inv(M0), 2)
    d0, d1, d2 = c.config.d_bounds
    expect = minv * (d0 + d1 * np.linalg.norm(q) + d2 * np.linalg.norm(dq) ** 2)
    assert out.scalars["delta"] == pytest.approx(expect, rel=1e-12)
    assert (out.scalars["d0"], out.scalars["d1"], out.scalars["d2"]) == (9.5, 2.2, 2.8)
    assert out.scalars["tf"] == 1.0 and out.scalars["tau_max"] == 50.0


@pytest.mark.parametrize("n_j", [2, 3])
def test_inverse_norms(n_j: int) -> None:
    rng = np.random.default_rng(n_j)
    B = rng.normal(size=(n_j, n_j))
    M = B @ B.T + n_j * np.eye(n_j)
    inv = np.linalg.inv(M)
    assert inverse_norm_spd(M, 0) == pytest.approx(np.linalg.norm(inv, 2), rel=1e-12)
    assert inverse_norm_spd(M, 1) == pytest.approx(np.linalg.norm(inv, "fro"), rel=1e-12)


# -------------------------------------------------------------------------- regularisation
@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("t0", [0.0, 3.25])
def test_finite_at_around_and_far_after_tf(mode: str, t0: float) -> None:
    # the printed law divides by tf - t = 0 at t0 + tf; ours never does
    c = _ctrl(mode, switching="sign", saturation="none")
    ref = PaperReference()
    q, dq = _vec(1.0, 1.5), _vec(0.0, -2.0)
    c.step(t0, q, dq, *ref.sample(t0))
    tf = c.config.tf
    for t in (t0 + tf - 1e-12, t0 + tf, t0 + tf + 1e-12, t0 + tf + 5.0, t0 + 1e6):
        out = c.step(t, q + 0.01, dq, *ref.sample(t))
        for arr in (out.tau_cmd, out.tau_unsat, out.s, out.z):
            assert np.all(np.isfinite(arr)), (t, out)
        # after tf - δ the surface is the linear s = e2 + (n/δ) e1 and z = 0
        np.testing.assert_allclose(out.s, out.e2 + c.config.n * out.e1 / c.config.delta, rtol=1e-12)
        assert np.all(out.z == 0.0) or t < t0 + tf


# -------------------------------------------------------------------- saturation of the law
@settings(max_examples=150, deadline=None)
@given(
    st.floats(-1e3, 1e3),
    st.floats(-1e3, 1e3),
    st.floats(-1e4, 1e4),
    st.floats(-1e4, 1e4),
    st.floats(1.0, 1e8),
    st.floats(0.0, 10.0),
    st.sampled_from(["smooth", "tanh", "clip"]),
    st.sampled_from(MODES),
)
def test_command_never_exceeds_tau_max(
    q1: float, q2: float, w1: float, w2: float, K: float, t: float, sat: str, mode: str
) -> None:
    c = _ctrl(mode, K=K, saturation=sat, tau_max=50.0)
    c.step(0.0, _vec(0.0, 0.0), Z2, Z2, Z2, Z2)
    out = c.step(t, _vec(q1, q2), _vec(w1, w2), Z2, Z2, Z2)
    assert np.all(np.abs(out.tau_cmd) <= 50.0), out.tau_cmd
    np.testing.assert_array_equal(out.saturated, np.abs(out.tau_unsat) >= 50.0)


def test_saturation_none_passes_the_law_through() -> None:
    c = _ctrl("rtvsmc", saturation="none")
    out = c.step(0.0, _vec(1.0, 1.5), _vec(3.0, -2.0), Z2, Z2, Z2)
    assert np.array_equal(out.tau_cmd, out.tau_unsat)
    assert np.abs(out.tau_cmd).max() > 50.0


# ------------------------------------------------------------------------------- adaptation
def test_adaptive_estimates_never_decrease_and_cap() -> None:
    sc = paper_scenario(duration=0.6)
    c = _ctrl("atvsmc", lambda_gains=(2.0, 1.0, 0.5), d_hat_max=0.5)
    res = simulate(sc, c)
    d = np.stack([res.scalars[f"d{i}"] for i in range(3)], axis=1)
    assert np.all(np.diff(d, axis=0) >= 0.0)  # every step
    assert d[0].tolist() == [0.0, 0.0, 0.0]
    assert d.max() == 0.5 and np.all(d <= 0.5)  # the cap is reached and holds
    assert np.all(c.d_hat <= 0.5)
    uncapped = simulate(sc, _ctrl("atvsmc", lambda_gains=(2.0, 1.0, 0.5)))
    assert max(uncapped.scalars[f"d{i}"].max() for i in range(3)) > 0.5


def test_adaptation_is_explicit_euler_with_dt_cap_and_ignores_repeats() -> None:
    c = _ctrl("atvsmc", lambda_gains=(1.0, 1.0, 1.0), adapt_dt_max=0.05)
    q, dq = _vec(0.3, 0.2), _vec(0.5, 0.1)
    c.step(0.0, q, dq, Z2, Z2, Z2)
    assert np.all(c.d_hat == 0.0) and np.all(c._rate == 0.0)  # s(t0) = 0: rate 0
    c.step(0.001, q + 0.1, dq, Z2, Z2, Z2)
    assert np.all(c.d_hat == 0.0)  # uses the rate of sample 0
    rate = c._rate.copy()
    assert np.all(rate > 0.0)
    c.step(0.002, q + 0.1, dq, Z2, Z2, Z2)  # d̂(2) = d̂(1) + h rate(1)
    np.testing.assert_allclose(c.d_hat, 0.001 * rate, rtol=1e-15)
    d1, rate1 = c.d_hat.copy(), c._rate.copy()
    c.step(0.002, q + 0.1, dq, Z2, Z2, Z2)  # a repeated stamp integrates nothing
    np.testing.assert_array_equal(c.d_hat, d1)
    c.step(10.0, q + 0.1, dq, Z2, Z2, Z2)  # a long gap integrates at most adapt_dt_max
    np.testing.assert_allclose(c.d_hat, d1 + 0.05 * rate1, rtol=1e-15)


def test_rtvsmc_bounds_stay_constant() -> None:
    res = simulate(paper_scenario(duration=0.2), _ctrl("rtvsmc"))
    assert np.all(res.scalars["d0"] == 9.5) and np.all(res.scalars["d2"] == 2.8)


# ------------------------------------------- the compiled step equals the generic step path
@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize(
    "opts",
    [
        {},
        {"switching": "sign", "saturation": "clip"},
        {
            "saturation": "tanh",
            "inverse_norm": "frobenius",
            "K": (80.0, 150.0),
            "lambda_gains": (1.0, 0.1, 0.2),
        },
    ],
)
def test_fast_step_is_bit_identical_to_the_generic_path(mode: str, opts: dict) -> None:
    fast = _ctrl(mode, **opts)
    slow = _ctrl(mode, GenericTwoLink(), **opts)
    assert fast._prm is not None and slow._prm is None
    rng = np.random.default_rng(7)
    ref = PaperReference()
    for k in range(300):
        t = k * 1e-3 if k != 150 else 0.149  # includes a repeated-then-backwards sample
        if k == 200:
            fast.request_rearm()
            slow.request_rearm()
        if k == 250:
            new = replace(fast.config, K=(60.0,), eta=1.0)
            fast.reconfigure(new, rearm=False)
            slow.reconfigure(new, rearm=False)
        q, dq = rng.uniform(-2, 2, 2), rng.uniform(-3, 3, 2)
        a = fast.step(t, q, dq, *ref.sample(t))
        b = slow.step(t, q, dq, *ref.sample(t))
        for name in ("tau_cmd", "tau_unsat", "e1", "e2", "s", "z", "saturated"):
            assert np.array_equal(getattr(a, name), getattr(b, name)), (k, name)
        assert a.t_manoeuvre == b.t_manoeuvre and a.scalars == b.scalars
    assert np.array_equal(fast.d_hat, slow.d_hat) and fast.t0 == slow.t0


def test_output_is_a_controller_output() -> None:
    c = _ctrl("atvsmc")
    c.step(0.0, _vec(1.0, 1.5), Z2, Z2, Z2, Z2)
    out = c.step(0.001, _vec(1.0, 1.5), Z2, Z2, Z2, Z2)  # the compiled path
    assert type(out) is ControllerOutput
    assert out.tau_cmd.shape == (2,) and out.saturated.dtype == bool
    assert set(out.scalars) == {"tf", "tau_max", "delta", "d0", "d1", "d2"}
    assert all(type(v) is float for v in out.scalars.values())
    with pytest.raises(AttributeError):
        out.t_manoeuvre = 3.0  # type: ignore[misc]  # still frozen
    rebuilt = ControllerOutput(**{k: getattr(out, k) for k in out.__dataclass_fields__})
    assert vars(rebuilt).keys() == vars(out).keys()  # fast() fills exactly the dataclass fields


# ---------------------------------------------------------------------------- input checks
@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("armed", [False, True])
def test_refuses_non_finite_inputs_and_keeps_its_state(mode: str, armed: bool) -> None:
    c = _ctrl(mode)
    if armed:
        c.step(0.0, _vec(1.0, 1.5), Z2, Z2, Z2, Z2)
    state = (c.t0, c.A.copy(), c.d_hat.copy(), c._t_prev)
    for bad in ([math.nan, 0.0], [0.0, math.inf]):
        for slot in range(5):
            args = [_vec(1.0, 1.5), Z2, Z2, Z2, Z2]
            args[slot] = np.array(bad)
            with pytest.raises(ValueError, match="non-finite"):
                c.step(0.002, *args)
    with pytest.raises(ValueError, match="non-finite"):
        c.step(math.nan, _vec(1.0, 1.5), Z2, Z2, Z2, Z2)
    with pytest.raises(ValueError, match="shape"):
        c.step(0.002, _vec(1.0, 1.5, 2.0), Z2, Z2, Z2, Z2)
    assert c.t0 == state[0] and np.array_equal(c.A, state[1])
    assert np.array_equal(c.d_hat, state[2]) and c._t_prev == state[3]


def test_accepts_lists_and_int_time() -> None:
    c = _ctrl("rtvsmc")
    a = c.step(0, [1.0, 1.5], [0.0, 0.0], [0.0, 0.0], [0.0, 0.0], [0.0, 0.0])
    b = c.step(1, (1.0, 1.5), (0.0, 0.0), (0.0, 0.0), (0.0, 0.0), (0.0, 0.0))
    assert np.all(np.isfinite(a.tau_cmd)) and np.all(np.isfinite(b.tau_cmd))


def test_reconfigure_with_and_without_rearm() -> None:
    c = _ctrl("rtvsmc")
    c.step(0.0, _vec(1.0, 1.5), Z2, Z2, Z2, Z2)
    base = c.step(0.1, _vec(1.0, 1.5), Z2, Z2, Z2, Z2)
    c.reconfigure(replace(c.config, K=(10.0,)), rearm=False)
    out = c.step(0.1, _vec(1.0, 1.5), Z2, Z2, Z2, Z2)
    assert c.t0 == 0.0 and not np.array_equal(out.tau_unsat, base.tau_unsat)
    c.reconfigure(replace(c.config, tf=2.0), rearm=True)
    out = c.step(0.2, _vec(1.0, 1.5), Z2, Z2, Z2, Z2)
    assert c.t0 == 0.2 and out.t_manoeuvre == 0.0 and out.scalars["tf"] == 2.0
    with pytest.raises(Exception, match="K"):
        c.reconfigure(replace(c.config, K=(1.0, 2.0, 3.0)), rearm=False)
    assert c.config.tf == 2.0 and c._K.shape == (2,)  # the refused config changed nothing


# ------------------------------------------------------------------------------- n joints
@pytest.mark.parametrize("mode", MODES)
def test_three_joint_toy_model_converges_at_tf(mode: str) -> None:
    model = DecoupledMasses((1.0, 2.0, 3.0), g0=9.81)
    ref = SinusoidReference(
        offset=(0.5, -0.2, 0.1),
        amplitude=(0.3, 0.2, 0.4),
        frequency=(0.5, 0.3, 0.2),
        phase=(0.0, 1.0, 2.0),
    )
    tf, h_ns = 0.6, 1_000_000
    c = _ctrl(mode, model, tf=tf, n=4.0, p=4.0, saturation="none", K=(50.0, 60.0, 70.0))
    plant = Plant(model, step_ns=250_000, q0=[1.0, 0.5, -0.6], dq0=[0.5, -1.0, 0.0])
    err = []
    for k in range(1000):  # 1 s
        t = k * h_ns / 1e9
        out = c.step(t, plant.q, plant.dq, *ref.sample(t))
        assert out.tau_cmd.shape == (3,) and np.all(np.isfinite(out.tau_cmd))
        err.append(np.abs(out.e1).max())
        plant.advance(k * h_ns, h_ns, out.tau_cmd)
    err_arr = np.array(err)
    assert err_arr[0] > 0.5
    assert err_arr[300] > 1e-2  # not converged at tf/2 ...
    assert err_arr[600:].max() < 1e-4  # ... converged at tf = 0.6 s and held after it
