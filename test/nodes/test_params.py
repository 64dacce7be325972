"""Parameter <-> config mapping (tvsmc_ros/nodes/params.py) and the reference look-up rule."""

from __future__ import annotations

import math
from dataclasses import fields

import numpy as np
import pytest
from rcl_interfaces.msg import ParameterType

from tvsmc_ros.core.config import ConfigError
from tvsmc_ros.core.controllers import TVSMCConfig
from tvsmc_ros.nodes.messages import ReferenceWindow
from tvsmc_ros.nodes.params import (
    MODES,
    build_config,
    config_parameters,
    default_config_parameters,
    field_descriptor,
)
from tvsmc_ros.nodes.reference_lookup import ReferenceBuffer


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


def _window(t0_ns: int, points: int = 10) -> ReferenceWindow:
    t = (t0_ns + np.arange(points) * 1_000_000) / 1e9
    q = np.stack([np.sin(t), t * t], axis=1)
    dq = np.stack([np.cos(t), 2 * t], axis=1)
    ddq = np.stack([-np.sin(t), np.full_like(t, 2.0)], axis=1)
    return ReferenceWindow(t0_ns, np.arange(points, dtype=np.int64) * 1_000_000, q, dq, ddq)


def test_reference_lookup_exact_then_taylor_then_none():
    buf = ReferenceBuffer(max_extrapolation_ns=2_000_000)
    assert buf.lookup(0) is None
    buf.add(_window(0))
    buf.add(_window(5_000_000))
    exact = buf.lookup(3_000_000)  # only in the older window
    assert exact is not None and not exact.extrapolated
    assert exact.qd[1] == (0.003) ** 2
    assert buf.lookup(3_000_000, allow_extrapolation=False) is not None
    # 1.5 ms past the last point (14 ms): Taylor from it; exact for the quadratic joint.
    late = buf.lookup(15_500_000)
    assert late is not None and late.extrapolated
    assert late.qd[1] == pytest.approx(0.0155**2, abs=1e-15)
    assert late.dqd[1] == pytest.approx(2 * 0.0155, abs=1e-15)
    assert buf.lookup(15_500_000, allow_extrapolation=False) is None
    assert buf.lookup(16_500_000) is None  # beyond two periods
    assert buf.lookup(2_500_000) is not None and buf.lookup(2_500_000).extrapolated
    buf.add(_window(0, 3))  # a restart (earlier window) drops the newer ones
    assert buf.lookup(9_000_000) is None
