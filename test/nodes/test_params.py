"""Parameter <-> config mapping (tvsmc_ros/nodes/params.py)."""

from __future__ import annotations

import math
from dataclasses import fields

import pytest
from rcl_interfaces.msg import ParameterType

from tvsmc_ros.core.config import ConfigError
from tvsmc_ros.core.controllers import TVSMCConfig
from tvsmc_ros.nodes.params import (
    MODES,
    build_config,
    config_parameters,
    default_config_parameters,
    field_descriptor,
)


def test_every_tvsmc_field_is_a_parameter_of_the_same_name():
    params = config_parameters()
    for f in fields(TVSMCConfig):
        assert params[f.name] == (TVSMCConfig, f)
    assert set(MODES) >= {"rtvsmc", "atvsmc"}
    assert all(not name.startswith(("rtvsmc.", "atvsmc.")) for name in params)


def test_descriptors_come_from_the_field_metadata():
    by_name = {f.name: f for f in fields(TVSMCConfig)}
    tf = field_descriptor(by_name["tf"])
    assert "[s]" in tf.description and not tf.read_only
    assert tf.type == ParameterType.PARAMETER_DOUBLE
    assert tf.floating_point_range[0].from_value == 0.0
    assert math.isinf(tf.floating_point_range[0].to_value)
    rho = field_descriptor(by_name["rho"])
    assert (rho.floating_point_range[0].from_value, rho.floating_point_range[0].to_value) == (
        0.0,
        1.0,
    )
    assert field_descriptor(by_name["K"]).type == ParameterType.PARAMETER_DOUBLE_ARRAY
    assert field_descriptor(by_name["saturation"]).type == ParameterType.PARAMETER_STRING


def test_build_config_validates_the_whole_set():
    values = {name: v for name, v in default_config_parameters().items()}
    values = {k: tuple(v) if isinstance(v, list) else v for k, v in values.items()}
    assert build_config("rtvsmc", values) == TVSMCConfig()
    with pytest.raises(ConfigError, match="n - 1"):
        build_config("rtvsmc", {**values, "n": 7.0})
    assert build_config("rtvsmc", {**values, "n": 7.0, "p": 7.0}).n == 7.0
    with pytest.raises(ConfigError, match="mode"):
        build_config("pid", values)
    with pytest.raises(ConfigError, match=r"ctpd\.Kp"):
        build_config("ctpd", {**values, "ctpd.Kp": (-1.0,)})
