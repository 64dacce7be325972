"""ANFTSMC of ref [24] (tvsmc_ros.core.controllers.anftsmc): config, law, adaptation, loop."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tvsmc_ros.core.config import ConfigError
from tvsmc_ros.core.controllers.anftsmc import ANFTSMC, ANFTSMCConfig
from tvsmc_ros.core.models import TwoLinkArm
from tvsmc_ros.core.simulation import ideal_scenario, paper_scenario, run


def _sig(x, r):
    return np.abs(x) ** r * np.sign(x)


def test_defaults_are_the_papers_section_3_3_values() -> None:
    c = ANFTSMCConfig()
    assert (c.alpha, c.beta) == (2.0, pytest.approx(5.0 / 3.0))
    assert (c.k1, c.k2, c.k, c.eta) == ((1.0,), (1.0,), (250.0,), 0.5)
    assert c.lambda_gains == (0.01, 0.01, 0.01) and c.b_hat_init == (0.0, 0.0, 0.0)
    assert (c.switching, c.saturation, c.tau_max) == ("sign", "none", 50.0)


@pytest.mark.parametrize(
    ("changes", "field", "rule"),
    [
        ({"beta": 2.0}, "beta", "open interval"),
        ({"beta": 1.0}, "beta", "open interval"),
        ({"alpha": 1.5}, "alpha", "> beta"),
        ({"k1": 0.0}, "k1[0]", "> 0"),
        ({"k": (250.0, -1.0)}, "k[1]", "> 0"),
        ({"eta": -0.1}, "eta", ">= 0"),
        ({"lambda_gains": (0.01, 0.01)}, "lambda_gains", "3 entries"),
        ({"b_hat_max": math.nan}, "b_hat_max", "inf for none"),
        ({"switching": "tanh"}, "switching", "sign, fsat"),
        ({"saturation": "hard"}, "saturation", "smooth, tanh, clip, none"),
        ({"tau_max": 0.0}, "tau_max", "> 0"),
    ],
)
def test_invalid_config_is_refused_with_field_value_and_rule(changes, field, rule) -> None:
    with pytest.raises(ConfigError) as err:
        ANFTSMCConfig(**changes)
    assert err.value.field == field
    assert rule in err.value.rule
    assert field.split("[")[0] in str(err.value)


def test_mapping_round_trip_and_unknown_key() -> None:
    c = ANFTSMCConfig(k=(200.0, 300.0), saturation="clip")
    assert ANFTSMCConfig.from_mapping(c.to_mapping()) == c
    with pytest.raises(ConfigError, match="unknown option"):
        ANFTSMCConfig.from_mapping({"kk": 1.0})


def test_law_matches_eqs_78_79_written_independently() -> None:
    model = TwoLinkArm.nominal()
    c = ANFTSMCConfig(b_hat_init=(0.3, 0.2, 0.1))
    ctl = ANFTSMC(model, c)
    q, dq = np.array([0.9, 1.2]), np.array([0.4, -0.7])
    qd, dqd, ddqd = np.array([1.0, 1.1]), np.array([0.1, -0.2]), np.array([0.5, 0.3])
    out = ctl.step(0.0, q, dq, qd, dqd, ddqd)
    e1, e2 = q - qd, dq - dqd
    a, b = c.alpha, c.beta
    s = e1 + _sig(e1, a) + _sig(e2, b)
    eq = np.abs(e2) ** (2 - b) * (1 + a * np.abs(e1) ** (a - 1)) * np.sign(e2) / b
    gain = 0.3 + 0.2 * np.linalg.norm(q) + 0.1 * np.linalg.norm(dq) ** 2
    M0, h0 = model.terms(q, dq)
    tau = M0 @ (ddqd - eq - 250.0 * s - (gain + 0.5) * np.sign(s)) + h0
    np.testing.assert_allclose(out.s, s, rtol=1e-12)
    np.testing.assert_allclose(out.tau_unsat, tau, rtol=1e-12)
    np.testing.assert_array_equal(out.tau_cmd, out.tau_unsat)  # saturation "none"
    assert out.scalars["delta"] == pytest.approx(gain)
    np.testing.assert_array_equal(out.z, 0.0)


def test_law_is_nonsingular_at_zero_errors() -> None:
    ctl = ANFTSMC(TwoLinkArm.nominal())
    z = np.zeros(2)
    out = ctl.step(0.0, np.array([1.0, 1.0]), z, np.array([1.0, 1.0]), z, z)
    assert np.isfinite(out.tau_unsat).all()
    np.testing.assert_array_equal(out.s, 0.0)


def test_adaptation_is_explicit_euler_of_eqs_80_82() -> None:
    c = ANFTSMCConfig(lambda_gains=(0.5, 0.25, 0.125))
    ctl = ANFTSMC(TwoLinkArm.nominal(), c)
    q, dq = np.array([0.9, 1.2]), np.array([0.4, -0.7])
    qd, dqd, ddqd = np.array([1.0, 1.1]), np.array([0.1, -0.2]), np.zeros(2)
    out = ctl.step(0.0, q, dq, qd, dqd, ddqd)
    np.testing.assert_array_equal(ctl.b_hat, 0.0)  # first sample: nothing elapsed yet
    weight = float(np.sum(np.abs(out.s) * np.abs(dq - dqd) ** (c.beta - 1)))
    phi = np.array([1.0, np.linalg.norm(q), np.linalg.norm(dq) ** 2])
    out2 = ctl.step(0.002, q, dq, qd, dqd, ddqd)
    expected = 0.002 * np.array(c.lambda_gains) * weight * phi
    np.testing.assert_allclose(ctl.b_hat, expected, rtol=1e-12)
    assert out2.scalars["b_hat1"] == pytest.approx(expected[1])
    ctl.reset()
    np.testing.assert_array_equal(ctl.b_hat, 0.0)


def test_finite_time_convergence_on_the_exact_model() -> None:
    # exact model, no disturbance: reaching phase, then the NFTSM surface drives e1 to 0
    r = run("anftsmc", ideal_scenario(duration=3.0))
    a = np.abs(r.e1).max(axis=1)
    times = []
    for thr in (1e-2, 1e-3, 1e-4):
        above = np.nonzero(a >= thr)[0]
        assert above[-1] < len(a) - 1, f"|e1| never stays below {thr}"
        times.append(r.t[above[-1] + 1])
    assert times[0] < 2.5
    # finite time: each further decade takes less time than the previous one
    assert times[2] - times[1] < times[1] - times[0]
    assert a[-1] < 1e-5


@pytest.fixture(scope="module")
def paper_run():
    return run("anftsmc", paper_scenario(duration=4.0))


def test_paper_scenario_ultimately_bounded(paper_run) -> None:
    # paper gains: joint 1 settles below 1e-2; joint 2 keeps a residual of order
    # (uncertainty)/k because η + b̂ stays far below the uncertainty (b̂ adapts slowly)
    r = paper_run
    after = np.abs(r.e1[r.t >= 2.0]).max(axis=0)
    assert after[0] < 1e-2
    assert after[1] < 2.5e-2
    assert np.isfinite(r.tau_cmd).all()
    assert (np.diff(r.scalars["b_hat0"]) >= 0).all() and r.scalars["b_hat0"][-1] > 0


def test_unsaturated_default_commands_beyond_tau_max(paper_run) -> None:
    r = paper_run
    assert np.abs(r.tau_cmd).max() > 50.0
    assert r.saturated.any()
    assert np.abs(r.tau_applied).max() <= 50.0  # the plant's actuator still clips


@pytest.mark.parametrize("form", ["clip", "smooth", "tanh"])
def test_saturated_command_stays_within_tau_max(form) -> None:
    r = run("anftsmc", paper_scenario(duration=0.3), {"saturation": form, "tau_max": 40.0})
    assert np.isfinite(r.tau_cmd).all()
    assert np.abs(r.tau_cmd).max() <= 40.0
    assert np.abs(r.tau_unsat).max() > 40.0 and r.saturated.any()
