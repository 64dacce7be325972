"""AITSMC of ref [50] (tvsmc_ros.core.controllers.aitsmc): config, law, integral, adaptation."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from tvsmc_ros.core.config import ConfigError
from tvsmc_ros.core.controllers.aitsmc import AITSMC, AITSMCConfig
from tvsmc_ros.core.models import TwoLinkArm
from tvsmc_ros.core.simulation import ideal_scenario, paper_scenario, run


def _sig(x, r):
    return np.abs(x) ** r * np.sign(x)


def _a_sum(r):
    return sum(r.scalars[f"a_hat{j}"] for j in range(7))


def test_defaults_and_exponent_pairs() -> None:
    c = AITSMCConfig()
    assert (c.k1, c.k2, c.k, c.gamma, c.a_hat_init) == ((3.0,), (1.0,), (100.0,), (100.0,), (0.0,))
    assert (c.alpha, c.beta) == (9, 7)  # the printed (7, 9) swapped: α > β as required
    assert c.exponents == pytest.approx((7 / 9, 7 / 11))
    assert all(0 < x < 1 for x in c.exponents)  # terminal (finite-time) surface
    p = AITSMCConfig(exponent_pair="printed")
    assert (p.alpha, p.beta) == (7, 9)
    assert p.exponents == pytest.approx((9 / 7, 9 / 5))  # well defined, but not terminal
    assert (c.unit_vector, c.saturation, c.psi_error) == ("boundary_layer", "none", "e2")


@pytest.mark.parametrize(
    ("changes", "field", "rule"),
    [
        ({"exponent_pair": "7,9"}, "exponent_pair", "swapped, printed"),
        ({"k1": -3.0}, "k1[0]", "> 0"),
        ({"gamma": (1.0, 2.0, 3.0)}, "gamma", "1 or 7 entries"),
        ({"a_hat_init": (-1.0,)}, "a_hat_init[0]", ">= 0"),
        ({"mu": -1e-3}, "mu", ">= 0"),
        ({"unit_vector": "sign"}, "unit_vector", "literal, boundary_layer"),
        ({"boundary_epsilon": 0.0}, "boundary_epsilon", "> 0"),
        ({"psi_error": "e3"}, "psi_error", "e2, e1"),
        ({"integral_init": "one"}, "integral_init", "zero, cancel"),
        ({"feedback_sign": "+"}, "feedback_sign", "minus, plus"),
        ({"saturation": "soft"}, "saturation", "smooth"),
        ({"tau_max": -5.0}, "tau_max", "> 0"),
    ],
)
def test_invalid_config_is_refused_with_field_value_and_rule(changes, field, rule) -> None:
    with pytest.raises(ConfigError) as err:
        AITSMCConfig(**changes)
    assert err.value.field == field
    assert rule in err.value.rule


def test_mapping_round_trip_and_unknown_key() -> None:
    c = AITSMCConfig(gamma=(50.0,) * 7, unit_vector="literal")
    assert AITSMCConfig.from_mapping(c.to_mapping()) == c
    with pytest.raises(ConfigError, match="unknown option"):
        AITSMCConfig.from_mapping({"eta": 0.5})  # listed by the paper, used by no equation


@pytest.mark.parametrize(("form", "psi_error"), [("boundary_layer", "e2"), ("literal", "e1")])
def test_law_matches_eqs_83_86_written_independently(form, psi_error) -> None:
    model = TwoLinkArm.nominal()
    a_hat = np.linspace(0.1, 0.7, 7)
    c = AITSMCConfig(
        a_hat_init=tuple(a_hat),
        unit_vector=form,
        psi_error=psi_error,
        boundary_epsilon=0.07,
        mu=0.01,
    )
    ctl = AITSMC(model, c)
    q, dq = np.array([0.9, 1.2]), np.array([0.4, -0.7])
    qd, dqd, ddqd = np.array([1.0, 1.1]), np.array([0.1, -0.2]), np.array([0.5, 0.3])
    dt = 1e-3
    ctl.step(0.0, q, dq, qd, dqd, ddqd)
    out = ctl.step(dt, q, dq, qd, dqd, ddqd)
    e1, e2 = q - qd, dq - dqd
    r2, r1 = 7 / 9, 7 / 11
    f = 3.0 * _sig(e2, r2) + 1.0 * _sig(e1, r1)
    s = e2 + dt * f  # one explicit-Euler step of the integral from I(t0) = 0
    ns = np.linalg.norm(s)
    e6 = e1 if psi_error == "e1" else e2
    psi = np.array(
        [
            1,
            1 + np.linalg.norm(q),
            1 + np.linalg.norm(dq),
            1 + np.linalg.norm(dq) ** 2,
            1 + np.linalg.norm(_sig(e2, r2)),
            1 + np.linalg.norm(_sig(e6, r1)),
            1 + ns,
        ]
    )
    a_now = _a_after_first_step(c, q, dq, qd, dqd)
    u = s / ns if form == "literal" else s / (ns + 0.07)
    M0, h0 = model.terms(q, dq)
    tau = M0 @ (ddqd - f - 100.0 * s - (psi @ a_now) * u) + h0
    np.testing.assert_allclose(out.s, s, rtol=1e-12)
    np.testing.assert_allclose(out.tau_unsat, tau, rtol=1e-12)
    assert out.scalars["delta"] == pytest.approx(psi @ a_now)
    np.testing.assert_array_equal(out.z, 0.0)


def _a_after_first_step(c, q, dq, qd, dqd, dt=1e-3):
    """Â after one step: at t0, s = e2, so Â(1) = Â(0) + dt Γ Ψ(t0) (‖e2‖ + μ)."""
    e1, e2 = q - qd, dq - dqd
    r2, r1 = c.exponents
    e6 = e1 if c.psi_error == "e1" else e2
    psi0 = np.array(
        [
            1,
            1 + np.linalg.norm(q),
            1 + np.linalg.norm(dq),
            1 + np.linalg.norm(dq) ** 2,
            1 + np.linalg.norm(_sig(e2, r2)),
            1 + np.linalg.norm(_sig(e6, r1)),
            1 + np.linalg.norm(e2),
        ]
    )
    return np.array(c.a_hat_init) + dt * 100.0 * psi0 * (np.linalg.norm(e2) + c.mu)


def test_chi_is_zero_on_the_surface_and_integral_cancel_option() -> None:
    ctl = AITSMC(TwoLinkArm.nominal(), AITSMCConfig(integral_init="cancel", mu=0.1))
    q, dq = np.array([0.9, 1.2]), np.array([0.4, -0.7])
    out = ctl.step(0.0, q, dq, np.array([1.0, 1.1]), np.array([0.1, -0.2]), np.zeros(2))
    np.testing.assert_allclose(out.s, 0.0, atol=1e-15)  # I(t0) = -e2(t0)
    ctl.step(0.01, q, dq, np.array([1.0, 1.1]), np.array([0.1, -0.2]), np.zeros(2))
    np.testing.assert_array_equal(ctl.a_hat, 0.0)  # χ(0) = 0: no adaptation on the surface


def test_exact_model_follows_the_terminal_surface_dynamics() -> None:
    # s(t0) = e2(0) = 0 in the paper scenario, so with the exact model s stays ~0 and each joint
    # obeys ë = -k1 sig^{7/9}(ė) - k2 sig^{7/11}(e) (eq 83 with ṡ = 0): integrate it separately
    sc = ideal_scenario(duration=2.0)
    r = run("aitsmc", sc)
    assert np.abs(r.s).max() < 1e-3

    def reduced(_t, x):
        return [x[1], -3.0 * _sig(x[1], 7 / 9) - 1.0 * _sig(x[0], 7 / 11)]

    for j in range(2):
        sol = solve_ivp(
            reduced,
            (0.0, r.t[-1]),
            [r.e1[0, j], r.e2[0, j]],
            rtol=1e-10,
            atol=1e-12,
            t_eval=r.t[::100],
        )
        np.testing.assert_allclose(r.e1[::100, j], sol.y[0], atol=5e-3)
    assert (np.abs(r.e1[-1]) < 0.7 * np.abs(r.e1[0])).all()


def test_printed_plus_sign_leaves_the_surface() -> None:
    # "-" is the equivalent control of eq 83 (s stays at 0 with the exact model); the printed
    # "+" is held near s ≈ 2 I'/k by the reaching law instead: bounded, but off the surface
    sc = ideal_scenario(duration=1.0)
    s_minus = np.abs(run("aitsmc", sc).s).max()
    s_plus = np.abs(run("aitsmc", sc, {"feedback_sign": "plus"}).s).max()
    assert s_minus < 1e-3 < 5e-3 < s_plus < 0.5


@pytest.fixture(scope="module")
def paper_runs():
    sc = paper_scenario(duration=5.0)
    runs = {
        form: run("aitsmc", sc, {"unit_vector": form}) for form in ("boundary_layer", "literal")
    }
    runs["dead_zone"] = run("aitsmc", sc, {"a_hat_dead_zone": 0.02})
    return runs


def _rate(r, t_a, t_b):
    a = _a_sum(r)
    return (a[int(round(t_b * 1000)) - 1] - a[int(round(t_a * 1000))]) / (t_b - t_a)


def test_boundary_layer_stays_bounded_and_adaptation_slows_down(paper_runs) -> None:
    r = paper_runs["boundary_layer"]
    assert np.isfinite(r.tau_cmd).all()
    assert np.abs(r.tau_unsat).max() < 50.0  # smooth enough to stay inside τmax unsaturated
    e = np.abs(r.e1)
    assert (e[-1] < 0.35 * e[0]).all()  # slow (paper gains) but converging
    # Â' slows down (not accelerating) but stays > 0: χ > 0 at every sampled step
    assert 0.0 < _rate(r, 3.5, 5.0) < _rate(r, 0.5, 2.0)


def test_dead_zone_makes_the_estimate_level_off(paper_runs) -> None:
    dz, bl = paper_runs["dead_zone"], paper_runs["boundary_layer"]
    assert 0.0 <= _rate(dz, 4.0, 5.0) < 0.05 * _rate(bl, 4.0, 5.0)
    assert _a_sum(dz)[-1] > 0.0
    assert _a_sum(dz)[-1] < _a_sum(bl)[-1]
    assert (np.abs(dz.e1[-1]) < 0.35 * np.abs(dz.e1[0])).all()


def test_literal_unit_vector_makes_the_estimate_run_away(paper_runs) -> None:
    lit, bl = paper_runs["literal"], paper_runs["boundary_layer"]
    # sampled: ‖s‖ never reaches 0, the full-amplitude switching keeps it away -> Â' grows
    assert _rate(lit, 3.5, 5.0) > 3.0 * _rate(lit, 0.5, 2.0)
    assert _rate(lit, 3.5, 5.0) > 3.0 * _rate(bl, 3.5, 5.0)
    assert np.abs(lit.tau_unsat).max() > 10.0 * np.abs(bl.tau_unsat).max()


def test_boundary_layer_is_only_stable_while_the_sampled_gain_is_below_two() -> None:
    # inside the layer the switching term is the linear gain ΨᵀÂ/ϵ: h (k + ΨᵀÂ/ϵ) ≈ 1.3 is
    # smooth, ≈ 3.8 chatters at full amplitude (the limit a growing Â reaches eventually)
    sc = paper_scenario(duration=0.5)
    tv = {}
    for a0 in (20.0, 60.0):
        r = run("aitsmc", sc, {"a_hat_init": (a0,)})
        tv[a0] = np.abs(np.diff(r.tau_cmd[200:], axis=0)).sum() / 0.3
        assert np.isfinite(r.tau_cmd).all()
    assert tv[60.0] > 50.0 * tv[20.0]


@pytest.mark.parametrize("form", ["clip", "smooth", "tanh"])
def test_saturated_command_stays_within_tau_max(form) -> None:
    r = run("aitsmc", paper_scenario(duration=0.3), {"saturation": form, "tau_max": 20.0})
    assert np.isfinite(r.tau_cmd).all()
    assert np.abs(r.tau_cmd).max() <= 20.0
    assert np.abs(r.tau_unsat).max() > 20.0 and r.saturated.any()
