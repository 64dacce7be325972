"""Batched closed loop (core/batch.py, batch_plant.py, batch_laws.py): run r of a batch is the
per-run ``simulate`` of the same scenario, for every controller, with and without numba; the
online metrics are those of ``compute_metrics``; runs do not influence each other."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from dataclasses import fields
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tvsmc_ros.core.batch import (
    BatchScenario,
    PerturbedScenario,
    concat_results,
    simulate_batch,
)
from tvsmc_ros.core.batch_laws import BATCH_MODES, HANDLED_OPTIONS, build_batch_law
from tvsmc_ros.core.batch_plant import (
    arm_constants,
    batch_rk4,
    batch_rk4_arrays,
    batch_rk4_loop,
)
from tvsmc_ros.core.config import ConfigError
from tvsmc_ros.core.controllers import CONTROLLERS, build_controller
from tvsmc_ros.core.integrators import rk4_two_link
from tvsmc_ros.core.jit import JIT_ENABLED
from tvsmc_ros.core.metrics import compute_metrics
from tvsmc_ros.core.models import TwoLinkParams
from tvsmc_ros.core.simulation import simulate

REPO = Path(__file__).resolve().parents[2]
TOL_RAD = 1e-9


def _batch(
    R: int = 4, duration: float = 0.3, seed: int = 7, gravity: str = "printed", **kw: object
) -> BatchScenario:
    """R runs with clearly different masses, inertias, disturbance scales and starts."""
    rng = np.random.default_rng(seed)
    p = np.tile(TwoLinkParams(gravity_form=gravity).as_array(), (R, 1))
    p[:, [0, 1, 4, 5]] *= rng.uniform(0.75, 1.35, (R, 4))
    return BatchScenario(
        params=p,
        dist_scale=rng.uniform(0.0, 2.0, R),
        q0=np.array([1.0, 1.5]) + rng.uniform(-0.2, 0.2, (R, 2)),
        dq0=np.array([0.0, -2.0]) + rng.uniform(-0.3, 0.3, (R, 2)),
        gravity_form=gravity,
        duration=duration,
        **kw,
    )


def _compare_with_simulate(batch: BatchScenario, mode: str, config: dict | None = None) -> float:
    res = simulate_batch(batch, mode, config, record=True)
    assert res.series is not None
    worst = 0.0
    for r in range(batch.n_runs):
        sc = batch.run_scenario(r)
        ref = simulate(sc, build_controller(mode, sc.nominal_model(), config or {}))
        for name in ("q", "dq", "e1"):
            worst = max(worst, float(np.abs(getattr(ref, name) - res.series[name][:, r]).max()))
        np.testing.assert_allclose(res.series["tau_cmd"][:, r], ref.tau_cmd, rtol=0, atol=1e-7)
        np.testing.assert_array_equal(res.series["t"], ref.t)
    return worst


# --------------------------------------------------------------- same loop as simulate()
@pytest.mark.parametrize("mode", BATCH_MODES)
def test_every_run_equals_the_per_run_simulate(mode: str) -> None:
    batch = _batch()
    assert len({tuple(r) for r in batch.params}) == batch.n_runs  # all runs differ
    worst = _compare_with_simulate(batch, mode)
    assert worst <= TOL_RAD, worst


@pytest.mark.parametrize(
    ("mode", "config", "gravity"),
    [
        ("rtvsmc", {"saturation": "tanh", "inverse_norm": "frobenius", "tf": 0.2}, "physical"),
        ("atvsmc", {"saturation": "clip", "K": [100.0, 140.0], "tf": 0.15}, "printed"),
        ("ctpd", {"Kp": [80.0, 120.0], "saturation": "smooth"}, "physical"),
        ("anftsmc", {"switching": "fsat", "saturation": "tanh"}, "printed"),
        (
            "aitsmc",
            {"integral_init": "cancel", "psi_error": "e1", "a_hat_dead_zone": 0.01},
            "printed",
        ),
        (
            "aitsmc",
            {"feedback_sign": "plus", "exponent_pair": "printed", "unit_vector": "literal"},
            "physical",
        ),
    ],
)
def test_options_and_gravity_forms_also_match(mode: str, config: dict, gravity: str) -> None:
    # tf shorter than the run covers the regularised horizon after tf - δ
    worst = _compare_with_simulate(_batch(R=3, duration=0.3, gravity=gravity), mode, config)
    assert worst <= TOL_RAD, worst


_CHILD = r"""
import json, sys
import numpy as np
sys.path.insert(0, "test")
from core.test_batch import _batch, _compare_with_simulate
from tvsmc_ros.core.batch_laws import BATCH_MODES
from tvsmc_ros.core.jit import JIT_ENABLED
out = {"jit": JIT_ENABLED}
for mode in BATCH_MODES:
    out[mode] = _compare_with_simulate(_batch(R=3, duration=0.15), mode)
json.dump(out, sys.stdout)
"""


def test_numpy_only_path_matches_too() -> None:
    env = dict(os.environ, TVSMC_JIT="0")
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(REPO), env.get("PYTHONPATH", "")) if p)
    res = subprocess.run(
        [sys.executable, "-c", _CHILD],
        cwd=REPO,
        env=env,
        capture_output=True,
        text=True,
        timeout=240,
        check=False,
    )
    assert res.returncode == 0, res.stderr
    out = json.loads(res.stdout)
    assert out.pop("jit") is False
    assert set(out) == set(BATCH_MODES)
    assert all(v <= TOL_RAD for v in out.values()), out


# ----------------------------------------------------------------------- batched plant
def test_the_loop_form_is_used_exactly_when_numba_is() -> None:
    assert batch_rk4 is (batch_rk4_loop if JIT_ENABLED else batch_rk4_arrays)


@settings(max_examples=25, deadline=None)
@given(
    st.lists(st.floats(-3.0, 3.0), min_size=4, max_size=4),
    st.floats(0.5, 1.5),
    st.floats(0.0, 3.0),
    st.floats(-60.0, 60.0),
    st.sampled_from(["printed", "physical"]),
    st.sampled_from([batch_rk4_arrays, batch_rk4_loop]),
)
def test_batched_rk4_is_the_scalar_rk4_per_run(
    x: list[float], f: float, scale: float, tau: float, gravity: str, rk4: object
) -> None:
    prm = [
        TwoLinkParams(gravity_form=gravity).perturbed(f),
        TwoLinkParams(gravity_form=gravity).perturbed(2.0 - f),
    ]
    P = np.stack([p.as_array() for p in prm])
    xs = np.array([x, x[::-1]], dtype=np.float64)
    scales = np.array([scale, 0.5 * scale])
    taus = np.array([[tau, -tau], [0.3 * tau, tau]])
    got = rk4(
        arm_constants(P),
        gravity == "physical",
        scales,
        xs[:, 0].copy(),
        xs[:, 1].copy(),
        xs[:, 2].copy(),
        xs[:, 3].copy(),
        3_000_000,
        100_000,
        10,
        taus[:, 0].copy(),
        taus[:, 1].copy(),
    )
    for r in range(2):
        want = rk4_two_link(P[r], scales[r], xs[r], 3_000_000, 100_000, 10, taus[r, 0], taus[r, 1])
        np.testing.assert_allclose([g[r] for g in got], want, rtol=1e-13, atol=1e-13)


# ------------------------------------------------------------------------ online metrics
def test_online_metrics_equal_compute_metrics() -> None:
    batch = _batch(R=3, duration=0.5)
    res = simulate_batch(batch, "rtvsmc", {"tf": 0.2}, tol=0.05)
    assert res.tf == 0.2
    for r in range(3):
        sc = batch.run_scenario(r)
        sim = simulate(sc, build_controller("rtvsmc", sc.nominal_model(), {"tf": 0.2}))
        m = compute_metrics(sim.t, sim.e1, sim.tau_cmd, tf=0.2, tau_max=50.0, thresholds=(0.05,))
        np.testing.assert_allclose(res.iae[r], m.iae, rtol=1e-12)
        np.testing.assert_allclose(res.isv[r], m.isv, rtol=1e-12)
        after = compute_metrics(
            sim.t, sim.e1, sim.tau_cmd, tf=0.2, tau_max=50.0, window=(0.2, float(sim.t[-1]))
        )
        np.testing.assert_allclose(res.iae_after_tf[r], after.iae, rtol=1e-12)
        np.testing.assert_allclose(res.max_e1_after_tf[r], m.max_e1_after_tf, rtol=1e-15)
        np.testing.assert_allclose(res.peak_tau[r], m.peak_tau, rtol=1e-15)
        np.testing.assert_allclose(res.e1_final[r], sim.e1[-1], rtol=0, atol=0)
        # settling time on both joints = the later of the two per-joint settling times
        per_joint = m.settle_time[0.05]
        want = math.nan if any(math.isnan(v) for v in per_joint) else max(per_joint)
        np.testing.assert_allclose(res.settle_time[r], want, rtol=1e-15)
        assert bool(res.met_tf[r]) == bool(max(m.max_e1_after_tf) < 0.05)


def test_met_tf_discriminates() -> None:
    # ctpd (no prescribed time) misses a tight tolerance right after tf; RTVSMC meets it
    batch = _batch(R=3, duration=1.3)
    tv = simulate_batch(batch, "rtvsmc", tol=1e-2)
    pd = simulate_batch(batch, "ctpd", tf=1.0, tol=1e-3)
    assert tv.met_tf.all()
    assert not pd.met_tf.any()
    assert np.all(pd.max_e1_after_tf.max(axis=1) >= 1e-3)


def test_a_horizon_beyond_the_run_is_never_met() -> None:
    res = simulate_batch(_batch(R=2, duration=0.2), "rtvsmc", tf=1.0)
    assert np.isnan(res.max_e1_after_tf).all()
    assert not res.met_tf.any()


# ------------------------------------------------------------- independence of the runs
def test_runs_are_independent_of_the_block_split() -> None:
    batch = _batch(R=5, duration=0.2)
    whole = simulate_batch(batch, "atvsmc")
    parts = [simulate_batch(batch.subset(sl), "atvsmc") for sl in (slice(0, 2), slice(2, 5))]
    joined = concat_results(parts)
    for name in joined.ARRAYS:
        np.testing.assert_array_equal(getattr(joined, name), getattr(whole, name), err_msg=name)


def test_a_diverging_run_is_flagged_and_leaves_the_others_alone() -> None:
    batch = _batch(R=3, duration=0.05)
    dq0 = batch.dq0.copy()
    dq0[1] = [1e200, 0.0]  # ‖q̇‖² overflows: the law's torque is not finite at t = 0
    bad = BatchScenario(
        params=batch.params,
        dist_scale=batch.dist_scale,
        q0=batch.q0,
        dq0=dq0,
        duration=batch.duration,
    )
    res = simulate_batch(bad, "rtvsmc")
    assert res.diverged.tolist() == [False, True, False]
    assert res.diverged_at[1] == 0.0 and np.isnan(res.diverged_at[[0, 2]]).all()
    assert np.isinf(res.iae[1]).all() and np.isnan(res.settle_time[1])
    assert not res.met_tf[1]
    sc = bad.run_scenario(1)
    with pytest.raises((FloatingPointError, ValueError)):
        simulate(sc, build_controller("rtvsmc", sc.nominal_model()))
    good = simulate_batch(batch.subset(np.array([0, 2])), "rtvsmc")
    np.testing.assert_array_equal(res.iae[[0, 2]], good.iae)


# ---------------------------------------------------------------------------- validation
def test_run_scenario_is_a_scenario_with_the_run_parameters() -> None:
    batch = _batch(R=2)
    sc = batch.run_scenario(1)
    assert isinstance(sc, PerturbedScenario)
    plant = sc.make_plant()
    np.testing.assert_array_equal(plant.model.packed, batch.params[1])
    assert plant.disturbance.effective_scale == batch.dist_scale[1]
    np.testing.assert_array_equal(plant.q, batch.q0[1])
    with pytest.raises(IndexError):
        batch.run_scenario(2)
    with pytest.raises(ConfigError, match="gravity_form"):
        PerturbedScenario(gravity_form="physical", plant_params=TwoLinkParams())


@pytest.mark.parametrize(
    ("field", "value", "match"),
    [
        ("params", np.ones((2, 7)), "shape"),
        ("params", np.zeros((2, 8)), "> 0"),
        ("dist_scale", np.array([1.0, -1.0]), ">= 0"),
        ("q0", np.ones((3, 2)), "shape"),
        ("dq0", np.array([[np.nan, 0.0], [0.0, 0.0]]), "finite"),
    ],
)
def test_bad_batches_are_refused(field: str, value: np.ndarray, match: str) -> None:
    b = _batch(R=2)
    kw = {"params": b.params, "dist_scale": b.dist_scale, "q0": b.q0, "dq0": b.dq0}
    kw[field] = value
    with pytest.raises(ConfigError, match=match):
        BatchScenario(**kw)


def test_gravity_flag_must_match_the_form_and_timing_is_checked() -> None:
    b = _batch(R=2)
    with pytest.raises(ConfigError, match="gravity"):
        BatchScenario(
            params=b.params, dist_scale=b.dist_scale, q0=b.q0, dq0=b.dq0, gravity_form="physical"
        )
    with pytest.raises(ConfigError, match="plant_step"):
        BatchScenario(params=b.params, dist_scale=b.dist_scale, q0=b.q0, dq0=b.dq0, plant_step=3e-4)


def test_build_batch_law_refuses_unknown_modes_and_options() -> None:
    nominal = TwoLinkParams()
    with pytest.raises(ConfigError, match="mode"):
        build_batch_law("pid", nominal, 2)
    with pytest.raises(ConfigError, match="unknown option"):
        build_batch_law("rtvsmc", nominal, 2, {"gain": 3})
    with pytest.raises(ConfigError, match="n_runs"):
        build_batch_law("ctpd", nominal, 0)
    assert build_batch_law("atvsmc", nominal, 3).mode == "atvsmc"


@pytest.mark.parametrize("mode", BATCH_MODES)
def test_every_option_of_the_scalar_law_is_implemented_by_the_batched_law(mode: str) -> None:
    # a new option of a scalar controller must be added to the batched law (and this list)
    names = {f.name for f in fields(CONTROLLERS[mode][1])}
    assert names == HANDLED_OPTIONS[mode], names ^ HANDLED_OPTIONS[mode]


def test_an_unimplemented_option_is_refused_not_ignored(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(HANDLED_OPTIONS, "ctpd", frozenset(("Kp", "Kd", "tau_max")))
    build_batch_law("ctpd", TwoLinkParams(), 2)  # default value: same law, accepted
    with pytest.raises(ConfigError, match="not implemented by the batched ctpd"):
        build_batch_law("ctpd", TwoLinkParams(), 2, {"saturation": "tanh"})


def test_concat_refuses_mixed_results() -> None:
    b = _batch(R=1, duration=0.01)
    with pytest.raises(ValueError, match="differ"):
        concat_results([simulate_batch(b, "rtvsmc"), simulate_batch(b, "ctpd")])
    with pytest.raises(ValueError, match="no results"):
        concat_results([])
