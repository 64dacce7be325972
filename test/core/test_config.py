"""Configuration validation: every invalid value is refused with field, value and rule named.

Covers the helpers of ``core/config.py`` and every validated configuration object of the core
(``TVSMCConfig``, ``TwoLinkParams``, ``Disturbance``, ``Scenario``, the references, ``Plant``).
"""

from __future__ import annotations

import math
from dataclasses import fields
from typing import Any

import numpy as np
import pytest
from core.toymodels import DecoupledMasses

from tvsmc_ros.core import config as cfgmod
from tvsmc_ros.core.config import ConfigError
from tvsmc_ros.core.controllers import build_controller
from tvsmc_ros.core.controllers.tvsmc import TVSMCConfig
from tvsmc_ros.core.disturbance import Disturbance
from tvsmc_ros.core.models import TwoLinkArm, TwoLinkParams
from tvsmc_ros.core.plant import Plant
from tvsmc_ros.core.simulation import Scenario
from tvsmc_ros.core.trajectories import (
    HoldReference,
    PointToPointReference,
    SinusoidReference,
    make_reference,
)


def _refused(fn: Any, field: str, rule_part: str, value: Any = ...) -> ConfigError:
    """Call ``fn``; assert it raises a ConfigError naming ``field`` and the rule."""
    with pytest.raises(ConfigError) as info:
        fn()
    err = info.value
    assert err.field == field, str(err)
    assert rule_part in err.rule, str(err)
    msg = str(err)
    assert msg.startswith(f"{field}="), msg
    assert "refused" in msg and err.rule in msg
    if value is not ...:
        assert repr(value) in msg or (isinstance(value, float) and math.isnan(value)), msg
    return err


# --------------------------------------------------------------------------------- helpers
def test_config_error_carries_field_value_rule() -> None:
    err = ConfigError("tf", -1.0, "must be > 0")
    assert (err.field, err.value, err.rule) == ("tf", -1.0, "must be > 0")
    assert str(err) == "tf=-1.0 refused: must be > 0"
    assert isinstance(err, ValueError)


@pytest.mark.parametrize("bad", ["1.0", None, True, False, [1.0], float("nan"), float("inf")])
def test_finite_refuses_non_numbers_and_non_finite(bad: Any) -> None:
    with pytest.raises(ConfigError) as info:
        cfgmod.finite("x", bad)
    assert info.value.field == "x"


def test_helpers_accept_and_convert() -> None:
    assert cfgmod.finite("x", 3) == 3.0 and isinstance(cfgmod.finite("x", 3), float)
    assert cfgmod.positive("x", 1e-300) == 1e-300
    assert cfgmod.non_negative("x", 0) == 0.0
    assert cfgmod.in_open_interval("x", 0.5, 0.0, 1.0) == 0.5
    assert cfgmod.in_half_open("x", 1.0, 0.0, 1.0) == 1.0
    assert cfgmod.one_of("x", "a", ("a", "b")) == "a"
    assert cfgmod.integer_in("x", 0, 0, 19) == 0 and cfgmod.integer_in("x", 19, 0, 19) == 19
    assert cfgmod.vector("x", 2) == (2.0,)
    assert cfgmod.vector("x", [1, 2], length=2) == (1.0, 2.0)
    assert cfgmod.ros_names("n", ("joint1", "ellbogen_gelenk_ü")) == ["joint1", "ellbogen_gelenk_ü"]


@pytest.mark.parametrize(
    ("call", "field", "rule"),
    [
        (lambda: cfgmod.positive("x", 0.0), "x", "> 0"),
        (lambda: cfgmod.non_negative("x", -1e-12), "x", ">= 0"),
        (lambda: cfgmod.in_open_interval("x", 1.0, 0.0, 1.0), "x", "open interval (0, 1)"),
        (lambda: cfgmod.in_half_open("x", 0.0, 0.0, 1.0), "x", "(0, 1]"),
        (lambda: cfgmod.one_of("x", "c", ("a", "b")), "x", "one of a, b"),
        (lambda: cfgmod.integer_in("x", 20, 0, 19), "x", "an integer in 0..19"),
        (lambda: cfgmod.integer_in("x", -1, 0, 19), "x", "an integer in 0..19"),
        (lambda: cfgmod.integer_in("x", 5.0, 0, 19), "x", "an integer in 0..19"),
        (lambda: cfgmod.integer_in("x", True, 0, 19), "x", "an integer in 0..19"),
        (lambda: cfgmod.one_of("x", 1, ("a", "b")), "x", "one of a, b"),
        (lambda: cfgmod.vector("x", "12"), "x", "list of numbers"),
        (lambda: cfgmod.vector("x", []), "x", "not be empty"),
        (lambda: cfgmod.vector("x", [1.0, "a"]), "x[1]", "real number"),
        (lambda: cfgmod.vector("x", [1.0], length=2), "x", "2 entries"),
        (lambda: cfgmod.vector("x", [1.0], allowed_lengths=(2, 3)), "x", "2 or 3 entries"),
        (lambda: cfgmod.vector("x", [1.0, -1.0], minimum=0.0), "x[1]", ">= 0"),
        (lambda: cfgmod.vector("x", [0.0], minimum=0.0, strict=True), "x[0]", "> 0"),
        (lambda: cfgmod.ros_names("n", ["a", ""]), "n[1]", "non-empty string"),
        (lambda: cfgmod.ros_names("n", ["a", 3]), "n[1]", "non-empty string"),
        (lambda: cfgmod.ros_names("n", ["a\x00b"]), "n[0]", "NUL"),
        (lambda: cfgmod.ros_names("n", ["\ud800"]), "n[0]", "UTF-8"),
        (lambda: cfgmod.ros_names("n", ["a", "b", "a"]), "n[2]", "differ"),
    ],
)
def test_helpers_refuse(call: Any, field: str, rule: str) -> None:
    _refused(call, field, rule)


# ----------------------------------------------------------------------------- TVSMCConfig
def test_defaults_are_the_papers() -> None:
    c = TVSMCConfig()
    assert (c.tf, c.n, c.p, c.eta) == (1.0, 5.0, 5.0, 0.5)
    assert c.K == (120.0,) and c.d_bounds == (9.5, 2.2, 2.8)
    assert c.lambda_gains == (0.01, 0.01, 0.01) and c.d_hat_init == (0.0, 0.0, 0.0)
    assert c.tau_max == 50.0 and c.saturation == "smooth" and c.switching == "fsat"
    assert c.inverse_norm == "spectral" and c.d_hat_max == math.inf


@pytest.mark.parametrize(
    ("changes", "field", "rule"),
    [
        ({"n": 1.0}, "n", "> 1"),
        ({"n": 0.5}, "n", "> 1"),
        ({"n": 5.0, "p": 4.0}, "p", "> n - 1 = 4"),
        ({"n": 5.0, "p": 3.0}, "p", "> n - 1 = 4"),
        ({"n": 1.5, "p": 0.9}, "p", ">= 1"),
        ({"tf": 0.0}, "tf", "> 0"),
        ({"tf": -1.0}, "tf", "> 0"),
        ({"K": -1.0}, "K[0]", "> 0"),
        ({"K": (120.0, 0.0)}, "K[1]", "> 0"),
        ({"eta": -0.5}, "eta", "> 0"),
        ({"eta": 0.0}, "eta", "> 0"),
        ({"d_bounds": (9.5, -2.2, 2.8)}, "d_bounds[1]", ">= 0"),
        ({"d_bounds": (9.5, 2.2)}, "d_bounds", "3 entries"),
        ({"lambda_gains": (0.01, 0.01, -0.01)}, "lambda_gains[2]", ">= 0"),
        ({"d_hat_init": (-1.0, 0.0, 0.0)}, "d_hat_init[0]", ">= 0"),
        ({"d_hat_init": (0.0, 6.0, 0.0), "d_hat_max": 5.0}, "d_hat_init[1]", "<= d_hat_max"),
        ({"d_hat_max": 0.0}, "d_hat_max", "> 0"),
        ({"d_hat_max": -1.0}, "d_hat_max", "> 0"),
        ({"adapt_dt_max": 0.0}, "adapt_dt_max", "> 0"),
        ({"epsilon": 0.0}, "epsilon", "> 0"),
        ({"epsilon": -0.1}, "epsilon", "> 0"),
        ({"rho": 0.0}, "rho", "open interval (0, 1)"),
        ({"rho": 1.0}, "rho", "open interval (0, 1)"),
        ({"rho": 1.5}, "rho", "open interval (0, 1)"),
        ({"tau_max": 0.0}, "tau_max", "> 0"),
        ({"tau_max": -50.0}, "tau_max", "> 0"),
        ({"delta": 0.0}, "delta", "(0, 1]"),
        ({"delta": -0.01}, "delta", "(0, 1]"),
        ({"delta": 1.0000001}, "delta", "(0, 1]"),
        ({"switching": "tanh"}, "switching", "one of sign, fsat"),
        ({"saturation": "hard"}, "saturation", "one of smooth, tanh, clip, none"),
        ({"inverse_norm": "max"}, "inverse_norm", "one of spectral, frobenius"),
    ],
)
def test_tvsmc_config_refuses(changes: dict[str, Any], field: str, rule: str) -> None:
    value = changes[field.split("[")[0]]
    if "[" in field and isinstance(value, tuple):
        value = value[int(field.split("[")[1][:-1])]
    elif "[" in field:
        value = float(value)
    _refused(lambda: TVSMCConfig(**changes), field, rule, value)


FLOAT_FIELDS = (
    "tf",
    "n",
    "p",
    "delta",
    "eta",
    "d_hat_max",
    "adapt_dt_max",
    "epsilon",
    "rho",
    "tau_max",
)
VECTOR_FIELDS = ("K", "d_bounds", "lambda_gains", "d_hat_init")
STRING_FIELDS = ("switching", "saturation", "inverse_norm")


def test_every_field_is_covered_by_the_type_tests() -> None:
    assert {f.name for f in fields(TVSMCConfig)} == set(
        FLOAT_FIELDS + VECTOR_FIELDS + STRING_FIELDS
    )


@pytest.mark.parametrize("name", FLOAT_FIELDS)
@pytest.mark.parametrize("bad", [float("nan"), float("inf"), -float("inf"), "1.0", True, None])
def test_every_float_field_refuses_non_finite_and_wrong_types(name: str, bad: Any) -> None:
    if name == "d_hat_max" and bad == float("inf"):
        assert TVSMCConfig(d_hat_max=bad).d_hat_max == math.inf  # inf = no cap (documented)
        return
    with pytest.raises(ConfigError) as info:
        TVSMCConfig(**{name: bad})
    assert info.value.field == name
    assert name in str(info.value)


@pytest.mark.parametrize("name", VECTOR_FIELDS)
@pytest.mark.parametrize("bad", [float("nan"), float("inf"), "abc", True, None])
def test_every_vector_field_refuses_non_finite_and_wrong_types(name: str, bad: Any) -> None:
    value = (bad, 1.0, 1.0) if name != "K" else bad
    with pytest.raises(ConfigError) as info:
        TVSMCConfig(**{name: value})
    assert info.value.field.startswith(name)


@pytest.mark.parametrize("name", STRING_FIELDS)
@pytest.mark.parametrize("bad", [1, None, True, "", "SIGN"])
def test_every_string_field_refuses_wrong_types(name: str, bad: Any) -> None:
    _refused(lambda: TVSMCConfig(**{name: bad}), name, "must be one of")


def test_p_exactly_n_minus_one_is_refused_and_just_above_accepted() -> None:
    _refused(lambda: TVSMCConfig(n=3.0, p=2.0), "p", "> n - 1 = 2")
    assert TVSMCConfig(n=3.0, p=2.0 + 1e-9).p == 2.0 + 1e-9
    assert TVSMCConfig(n=1.5, p=1.0).p == 1.0  # p = 1 is the smallest allowed


def test_normalised_types() -> None:
    c = TVSMCConfig(tf=2, n=3, p=3, K=[100, 120], d_bounds=[1, 2, 3])
    assert isinstance(c.tf, float) and isinstance(c.n, float)
    assert c.K == (100.0, 120.0) and c.d_bounds == (1.0, 2.0, 3.0)


def test_k_with_wrong_length_for_the_model_is_refused() -> None:
    cfg = TVSMCConfig(K=(1.0, 2.0, 3.0))
    _refused(
        lambda: build_controller("rtvsmc", TwoLinkArm.nominal(), cfg),
        "K",
        "must have 1 or 2 entries",
    )
    assert np.array_equal(TVSMCConfig(K=(1.0, 2.0)).gain_vector(2), [1.0, 2.0])
    assert np.array_equal(TVSMCConfig(K=7.0).gain_vector(3), [7.0, 7.0, 7.0])


def test_from_mapping_refuses_unknown_and_round_trips() -> None:
    err = _refused(lambda: TVSMCConfig.from_mapping({"tf": 1.0, "kp": 3.0}), "kp", "unknown option")
    assert "tf" in err.rule  # lists the known names
    c = TVSMCConfig(tf=2.0, K=(10.0, 20.0), switching="sign")
    assert TVSMCConfig.from_mapping(c.to_mapping()) == c
    assert c.to_mapping()["K"] == [10.0, 20.0]


def test_build_controller_refuses_unknown_mode_and_bad_config() -> None:
    _refused(lambda: build_controller("pid", TwoLinkArm.nominal()), "mode", "one of")
    _refused(
        lambda: build_controller("rtvsmc", TwoLinkArm.nominal(), 3),
        "config",
        "TVSMCConfig or a mapping",
    )
    _refused(
        lambda: build_controller("atvsmc", TwoLinkArm.nominal(), {"rho": 2.0}),
        "rho",
        "open interval",
    )


def test_metadata_declares_every_field() -> None:
    for f in fields(TVSMCConfig):
        meta = f.metadata
        assert {"description", "unit", "min", "max"} <= set(meta), f.name
        assert meta["description"], f.name


# --------------------------------------------------------------------- other config objects
@pytest.mark.parametrize("name", ["m1", "m2", "L1", "L2", "J1", "J2"])
@pytest.mark.parametrize("bad", [0.0, -1.0, float("nan"), float("inf"), "1", True])
def test_two_link_params_refuse(name: str, bad: Any) -> None:
    with pytest.raises(ConfigError) as info:
        TwoLinkParams(**{name: bad})
    assert info.value.field == name


@pytest.mark.parametrize("bad", [-9.81, float("nan"), float("inf"), "9.81", True])
def test_two_link_params_refuse_bad_gravity(bad: Any) -> None:
    with pytest.raises(ConfigError) as info:
        TwoLinkParams(g=bad)
    assert info.value.field == "g"


def test_two_link_params_gravity_form_and_factor() -> None:
    _refused(lambda: TwoLinkParams(gravity_form="flat"), "gravity_form", "printed, physical")
    _refused(lambda: TwoLinkParams().perturbed(0.0), "factor", "> 0")
    _refused(lambda: TwoLinkParams().perturbed(float("nan")), "factor", "finite")
    assert TwoLinkParams(g=0).g == 0  # zero gravity is allowed


@pytest.mark.parametrize("bad", [-1.0, float("nan"), float("inf"), "1", True])
def test_disturbance_refuses_bad_scale(bad: Any) -> None:
    with pytest.raises(ConfigError) as info:
        Disturbance(scale=bad)
    assert info.value.field == "disturbance.scale"


def test_disturbance_refuses_non_bool_enabled() -> None:
    _refused(lambda: Disturbance(enabled=1), "disturbance.enabled", "true or false")  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("changes", "field", "rule"),
    [
        ({"name": ""}, "name", "non-empty"),
        ({"gravity_form": "flat"}, "gravity_form", "one of"),
        ({"plant_factor": 0.0}, "plant_factor", "> 0"),
        ({"plant_factor": "1.2"}, "plant_factor", "real number"),
        ({"disturbance_scale": -1.0}, "disturbance_scale", ">= 0"),
        ({"disturbance_scale": float("nan")}, "disturbance_scale", "finite"),
        ({"disturbance_scale": "1"}, "disturbance_scale", "real number"),
        ({"q0": (1.0,)}, "q0", "2 entries"),
        ({"q0": (1.0, float("nan"))}, "q0[1]", "finite"),
        ({"dq0": (0.0, 1.0, 2.0)}, "dq0", "2 entries"),
        ({"duration": 0.0}, "duration", "> 0"),
        ({"duration": float("inf")}, "duration", "finite"),
        ({"duration": 1e-4}, "duration", ">= control_period"),
        ({"control_period": -1e-3}, "control_period", "> 0"),
        ({"control_period": 1e-10, "plant_step": 1e-10}, "control_period", "whole number of ns"),
        ({"plant_step": 1.5e-10}, "plant_step", "whole number of ns"),
        ({"plant_step": 3e-4}, "plant_step", "divide control_period"),
        ({"effort_limit": 0.0}, "effort_limit", "> 0"),
        ({"effort_limit": float("nan")}, "effort_limit", "> 0"),
        ({"effort_limit": "50"}, "effort_limit", "> 0"),
        ({"reference": HoldReference((0.0, 0.0, 0.0))}, "reference", "2-joint"),
        ({"reference": 3.0}, "reference", "2-joint"),
    ],
)
def test_scenario_refuses(changes: dict[str, Any], field: str, rule: str) -> None:
    _refused(lambda: Scenario(**changes), field, rule)


def test_scenario_accepts_inf_effort_limit_and_normalises() -> None:
    sc = Scenario(effort_limit=math.inf, q0=[1, 2], duration=1)
    assert sc.effort_limit == math.inf and sc.q0 == (1.0, 2.0) and sc.duration == 1.0
    assert sc.period_ns == 1_000_000 and sc.step_ns == 100_000 and sc.n_steps == 1000


@pytest.mark.parametrize(
    ("build", "field", "rule"),
    [
        (lambda: HoldReference(()), "hold.q", "not be empty"),
        (lambda: HoldReference((0.0, float("nan"))), "hold.q[1]", "finite"),
        (lambda: SinusoidReference(amplitude=(1.0,)), "sinusoid.amplitude", "2 entries"),
        (lambda: SinusoidReference(frequency=(-1.0, 1.0)), "sinusoid.frequency[0]", ">= 0"),
        (lambda: SinusoidReference(phase=("a", 0.0)), "sinusoid.phase[0]", "real number"),
        (lambda: PointToPointReference(goal=(1.0,)), "point_to_point.goal", "2 entries"),
        (lambda: PointToPointReference(duration=0.0), "point_to_point.duration", "> 0"),
        (lambda: PointToPointReference(t_start=-1.0), "point_to_point.t_start", ">= 0"),
        (lambda: make_reference("spline"), "profile", "one of paper, hold"),
        (lambda: make_reference("paper", q=(0.0, 0.0)), "profile", "takes no options"),
        (lambda: make_reference("hold", speed=1.0), "profile", "bad options"),
    ],
)
def test_references_refuse(build: Any, field: str, rule: str) -> None:
    _refused(build, field, rule)


@pytest.mark.parametrize(
    ("kwargs", "field", "rule"),
    [
        ({"step_ns": 0}, "integration_step", "positive number of ns"),
        ({"step_ns": 1e5}, "integration_step", "positive number of ns"),
        ({"step_ns": True}, "integration_step", "positive number of ns"),
        ({"effort_limit": 0.0}, "effort_limit", "> 0"),
        ({"effort_limit": float("nan")}, "effort_limit", "> 0"),
        ({"effort_limit": "50"}, "effort_limit", "> 0"),
        ({"q0": (1.0, 2.0, 3.0)}, "initial_q", "2 entries"),
        ({"dq0": (float("inf"), 0.0)}, "initial_dq[0]", "finite"),
        ({"disturbance": "eq77"}, "disturbance", "Disturbance or None"),
    ],
)
def test_plant_refuses(kwargs: dict[str, Any], field: str, rule: str) -> None:
    _refused(lambda: Plant(TwoLinkArm.true_plant(), **kwargs), field, rule)


def test_plant_refuses_a_non_model_and_eq77_on_three_joints() -> None:
    _refused(lambda: Plant("arm"), "model", "RobotModel")  # type: ignore[arg-type]
    _refused(lambda: Plant(DecoupledMasses(), Disturbance()), "disturbance.enabled", "2 joints")


def test_cap_takes_a_positive_number_or_inf_and_names_the_rule() -> None:
    from tvsmc_ros.core.config import ConfigError, cap

    assert cap("d_hat_max", 3) == 3.0 and isinstance(cap("d_hat_max", 3), float)
    assert cap("d_hat_max", float("inf")) == float("inf")
    for bad, rule in (
        (True, "a number"),
        ("5", "a number"),
        (float("nan"), "a number"),
        (0.0, "> 0"),
        (-1.0, "> 0"),
    ):
        with pytest.raises(ConfigError, match=rule):
            cap("d_hat_max", bad)  # type: ignore[arg-type]
