"""Controller registry (tvsmc_ros.core.controllers): every mode by name, configs, JIT-free path."""

from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tvsmc_ros.core.config import ConfigError
from tvsmc_ros.core.controllers import CONTROLLERS, Controller, build_controller
from tvsmc_ros.core.models import TwoLinkArm
from tvsmc_ros.core.simulation import paper_scenario, run

NEW_MODES = ("anftsmc", "aitsmc", "ctpd")
REPO = Path(__file__).resolve().parents[3]


def test_comparison_modes_are_registered() -> None:
    assert {"rtvsmc", "atvsmc", *NEW_MODES} <= set(CONTROLLERS)


@pytest.mark.parametrize("mode", sorted(CONTROLLERS))
def test_every_mode_builds_by_name_from_none_mapping_or_object(mode) -> None:
    cls, cfg_cls = CONTROLLERS[mode]
    model = TwoLinkArm.nominal()
    for config in (None, {}, cfg_cls(), cfg_cls().to_mapping()):
        ctl = build_controller(mode, model, config)
        assert isinstance(ctl, cls) and isinstance(ctl, Controller)
        assert ctl.mode == mode
    out = build_controller(mode, model).step(
        0.0,
        np.array([1.0, 1.5]),
        np.array([0.0, -2.0]),
        np.array([0.2, 2.5]),
        np.zeros(2),
        np.zeros(2),
    )
    assert out.tau_cmd.shape == (2,) and np.isfinite(out.tau_cmd).all()
    assert out.s.shape == out.z.shape == out.saturated.shape == (2,)
    assert out.scalars["tau_max"] == cfg_cls().tau_max


@pytest.mark.parametrize("mode", sorted(CONTROLLERS))
def test_config_fields_carry_ros_parameter_metadata(mode) -> None:
    cfg_cls = CONTROLLERS[mode][1]
    for f in dataclasses.fields(cfg_cls):
        assert set(f.metadata) == {"description", "unit", "min", "max"}, f.name
        assert f.metadata["description"], f.name
    assert {"saturation", "tau_max"} <= {f.name for f in dataclasses.fields(cfg_cls)}


def test_unknown_mode_option_and_config_type_are_refused() -> None:
    model = TwoLinkArm.nominal()
    with pytest.raises(ConfigError, match="mode='pid' refused: must be one of .*ctpd"):
        build_controller("pid", model)
    with pytest.raises(ConfigError, match="unknown option"):
        build_controller("aitsmc", model, {"alpha": 7})
    with pytest.raises(ConfigError, match="must be a ANFTSMCConfig or a mapping"):
        build_controller("anftsmc", model, CONTROLLERS["ctpd"][1]())


@pytest.mark.parametrize("mode", NEW_MODES)
def test_reconfigure_takes_new_gains_and_can_rearm(mode) -> None:
    ctl = build_controller(mode, TwoLinkArm.nominal())
    cfg = CONTROLLERS[mode][1](tau_max=10.0, saturation="clip")
    args = (
        np.array([1.0, 1.5]),
        np.array([0.0, -2.0]),
        np.array([0.2, 2.5]),
        np.zeros(2),
        np.zeros(2),
    )
    ctl.step(0.0, *args)
    ctl.reconfigure(cfg, rearm=True)
    out = ctl.step(0.001, *args)
    assert ctl.t0 == 0.001 and out.t_manoeuvre == 0.0
    assert np.abs(out.tau_cmd).max() <= 10.0


def _closed_loop(ctl: Controller, steps: int = 300) -> list[np.ndarray]:
    """Every output array of ``steps`` control periods of ``ctl`` on the paper scenario's
    plant (1 ms, from q(0) = [1, 1.5], q̇(0) = [0, -2]; the plant is made afresh each time)."""
    scn = paper_scenario()
    plant = scn.make_plant()
    out: list[np.ndarray] = []
    for k in range(steps):
        t = k * 1e-3
        qd, dqd, ddqd = scn.reference.sample(t)
        o = ctl.step(t, plant.q.copy(), plant.dq.copy(), qd, dqd, ddqd)
        out += [o.tau_cmd, o.tau_unsat, o.s, o.z, np.array(sorted(o.scalars.items()))[:, 1]]
        plant.advance(k * 1_000_000, 1_000_000, o.tau_cmd)
    return out


@pytest.mark.parametrize("mode", sorted(CONTROLLERS))
def test_reset_gives_back_a_fresh_controller(mode) -> None:
    # What the controller node does when the plant restarts (stamp back to 0): after reset()
    # the law must not remember the manoeuvre, its integrals or its adaptive estimates.
    fresh = _closed_loop(build_controller(mode, TwoLinkArm.nominal()))
    used = build_controller(mode, TwoLinkArm.nominal())
    _closed_loop(used, steps=500)
    used.reset()
    again = _closed_loop(used)
    assert len(again) == len(fresh)
    for a, b in zip(again, fresh, strict=True):
        np.testing.assert_array_equal(a, b)


_SNIPPET = """
import json, sys
from tvsmc_ros.core.jit import JIT_ENABLED
from tvsmc_ros.core.simulation import paper_scenario, run
out = {m: run(m, paper_scenario(duration=0.05)).tau_cmd.tolist() for m in sys.argv[1:]}
print(json.dumps({"jit": JIT_ENABLED, "tau": out}))
"""


def test_new_modes_give_the_same_numbers_without_numba() -> None:
    env = dict(os.environ, TVSMC_JIT="0", PYTHONPATH=str(REPO))
    proc = subprocess.run(
        [sys.executable, "-c", _SNIPPET, *NEW_MODES],
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
        check=True,
    )
    res = json.loads(proc.stdout)
    assert res["jit"] is False
    for mode in NEW_MODES:
        here = run(mode, paper_scenario(duration=0.05)).tau_cmd
        np.testing.assert_allclose(np.array(res["tau"][mode]), here, rtol=1e-9, atol=1e-9)
