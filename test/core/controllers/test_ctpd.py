"""Computed-torque PD baseline (tvsmc_ros.core.controllers.ctpd)."""

from __future__ import annotations

import numpy as np
import pytest

from tvsmc_ros.core.config import ConfigError
from tvsmc_ros.core.controllers.ctpd import CTPD, CTPDConfig
from tvsmc_ros.core.models import TwoLinkArm
from tvsmc_ros.core.simulation import ideal_scenario, paper_scenario, run


def test_defaults_are_critically_damped_at_10_rad_s() -> None:
    c = CTPDConfig()
    wn = np.sqrt(c.Kp[0])
    assert wn == pytest.approx(10.0)
    assert c.Kd[0] / (2.0 * wn) == pytest.approx(1.0)  # ζ = 1
    assert (c.saturation, c.tau_max) == ("clip", 50.0)


@pytest.mark.parametrize(
    ("changes", "field", "rule"),
    [
        ({"Kp": 0.0}, "Kp[0]", "> 0"),
        ({"Kd": (20.0, -1.0)}, "Kd[1]", "> 0"),
        ({"Kp": ()}, "Kp", "not be empty"),
        ({"Kd": "20"}, "Kd", "list of numbers"),
        ({"saturation": "sat"}, "saturation", "smooth, tanh, clip, none"),
        ({"tau_max": float("inf")}, "tau_max", "finite"),
    ],
)
def test_invalid_config_is_refused_with_field_value_and_rule(changes, field, rule) -> None:
    with pytest.raises(ConfigError) as err:
        CTPDConfig(**changes)
    assert err.value.field == field
    assert rule in err.value.rule


def test_per_joint_gains_must_match_the_joint_count() -> None:
    with pytest.raises(ConfigError, match="1 or 2 entries"):
        CTPD(TwoLinkArm.nominal(), CTPDConfig(Kp=(100.0, 100.0, 100.0)))
    assert CTPDConfig.from_mapping(CTPDConfig(Kp=(50.0, 80.0)).to_mapping()).Kp == (50.0, 80.0)


def test_law_and_filtered_error_written_independently() -> None:
    model = TwoLinkArm.nominal()
    ctl = CTPD(model, CTPDConfig(Kp=(100.0, 64.0), Kd=(20.0, 16.0), saturation="none"))
    q, dq = np.array([0.9, 1.2]), np.array([0.4, -0.7])
    qd, dqd, ddqd = np.array([1.0, 1.1]), np.array([0.1, -0.2]), np.array([0.5, 0.3])
    out = ctl.step(0.0, q, dq, qd, dqd, ddqd)
    e1, e2 = q - qd, dq - dqd
    M0, h0 = model.terms(q, dq)
    kp, kd = np.array([100.0, 64.0]), np.array([20.0, 16.0])
    np.testing.assert_allclose(out.tau_unsat, M0 @ (ddqd - kd * e2 - kp * e1) + h0, rtol=1e-12)
    np.testing.assert_allclose(out.s, e2 + kp / kd * e1, rtol=1e-12)
    np.testing.assert_array_equal(out.tau_cmd, out.tau_unsat)
    np.testing.assert_array_equal(out.z, 0.0)


def test_exact_model_gives_the_critically_damped_error_response() -> None:
    # e2(0) = 0 in the paper scenario: e1(t) = (1 + ωn t) e^{-ωn t} e1(0) for the exact model
    r = run("ctpd", ideal_scenario(duration=1.0), {"saturation": "none"})
    analytic = np.outer((1.0 + 10.0 * r.t) * np.exp(-10.0 * r.t), r.e1[0])
    np.testing.assert_allclose(r.e1, analytic, atol=3e-3)  # ZOH at 1 kHz: O(h) deviation
    assert (np.abs(r.e1[-1]) < 1e-3).all()


@pytest.fixture(scope="module")
def paper_run():
    return run("ctpd", paper_scenario(duration=2.0))


def test_paper_scenario_tracks_with_small_error(paper_run) -> None:
    # the residual is the +20 % model error and the disturbance divided by Kp (no integral)
    r = paper_run
    late = np.abs(r.e1[r.t >= 1.0]).max(axis=0)
    assert late[0] < 1e-2
    assert late[1] < 6e-2
    assert np.isfinite(r.tau_cmd).all()


def test_default_clip_keeps_the_command_within_tau_max(paper_run) -> None:
    r = paper_run
    assert np.abs(r.tau_cmd).max() <= 50.0
    assert r.saturated.any() and np.abs(r.tau_unsat).max() > 50.0


@pytest.mark.parametrize("form", ["smooth", "tanh"])
def test_other_saturations_stay_within_tau_max(form) -> None:
    r = run("ctpd", paper_scenario(duration=0.3), {"saturation": form, "tau_max": 30.0})
    assert np.isfinite(r.tau_cmd).all()
    assert np.abs(r.tau_cmd).max() <= 30.0 and r.saturated.any()
