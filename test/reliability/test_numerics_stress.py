"""Numerics under stress: the offline core and the real controller process stay finite and
|τ_cmd| <= τmax at every step, for every saturation form and both switching functions.

Stresses: huge initial errors (q0 = ±50 rad, q̇0 = ±100 rad/s), tf shorter than one control
period (tf = 1e-4 s with h = 1e-3 s), a tiny τmax (1e-6 N m), d̂ driven large (huge λ over a
long run), a huge K; and random combinations (hypothesis).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from tvsmc_ros.core.controllers import build_controller
from tvsmc_ros.core.saturation import SATURATION_FORMS
from tvsmc_ros.core.simulation import SimResult, paper_scenario, simulate
from tvsmc_ros.core.switching import SWITCHING_FUNCTIONS

HUGE_Q0 = {"q0": (50.0, -50.0), "dq0": (100.0, -100.0)}
STRESSES: dict[str, tuple[dict, dict]] = {
    # name: (scenario changes, controller config changes)
    "huge_errors": (HUGE_Q0, {}),
    "huge_errors_negative": ({"q0": (-50.0, 50.0), "dq0": (-100.0, 100.0)}, {}),
    "tf_below_one_period": ({}, {"tf": 1e-4}),
    "tf_below_period_huge_errors": (HUGE_Q0, {"tf": 1e-4}),
    "tiny_tau_max": (HUGE_Q0, {"tau_max": 1e-6}),
    "huge_K": (HUGE_Q0, {"K": (1e12,)}),
    "huge_lambda": ({}, {"lambda_gains": (1e6, 1e6, 1e6)}),
}
BOUNDED = [f for f in SATURATION_FORMS if f != "none"]


def _check(res: SimResult, tau_max: float, bounded: bool, effort_limit: float) -> None:
    for name in ("q", "dq", "e1", "e2", "s", "z", "tau_unsat", "tau_cmd", "tau_applied"):
        arr = getattr(res, name)
        bad = np.argwhere(~np.isfinite(arr))[:1]
        assert np.isfinite(arr).all(), f"{name} not finite at step {bad}"
    for name, arr in res.scalars.items():
        assert np.isfinite(arr).all(), f"{name} not finite"
    if bounded:
        assert np.max(np.abs(res.tau_cmd)) <= tau_max, np.max(np.abs(res.tau_cmd))
    assert np.max(np.abs(res.tau_applied)) <= effort_limit


@pytest.mark.parametrize("stress", list(STRESSES))
@pytest.mark.parametrize("saturation", SATURATION_FORMS)
@pytest.mark.parametrize("switching", SWITCHING_FUNCTIONS)
@pytest.mark.parametrize("mode", ["rtvsmc", "atvsmc"])
def test_offline_loop_stays_finite_and_bounded(
    mode: str, switching: str, saturation: str, stress: str
) -> None:
    sc_changes, cfg_changes = STRESSES[stress]
    duration = 20.0 if stress == "huge_lambda" else 0.3
    sc = paper_scenario(duration=duration, **sc_changes)
    cfg = {"switching": switching, "saturation": saturation, **cfg_changes}
    ctrl = build_controller(mode, sc.nominal_model(), cfg)
    res = simulate(sc, ctrl)
    _check(res, ctrl.config.tau_max, saturation != "none", sc.effort_limit)
    if stress == "huge_lambda" and mode == "atvsmc":
        assert res.scalars["d0"][-1] > 1e3, "d̂ did not grow: the stress did not happen"


def test_generic_and_fast_paths_agree_under_stress() -> None:
    """The compiled path must not hide a non-finite value the generic path would show."""
    sc = paper_scenario(duration=0.2, **HUGE_Q0)
    cfg = {"tf": 1e-4, "K": (1e9,), "saturation": "tanh", "switching": "sign"}
    fast = simulate(sc, build_controller("atvsmc", sc.nominal_model(), cfg), fast=True)
    slow = simulate(sc, build_controller("atvsmc", sc.nominal_model(), cfg), fast=False)
    assert np.array_equal(fast.tau_cmd, slow.tau_cmd)
    _check(fast, 50.0, True, 50.0)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    mode=st.sampled_from(["rtvsmc", "atvsmc"]),
    switching=st.sampled_from(SWITCHING_FUNCTIONS),
    saturation=st.sampled_from(BOUNDED),
    q0=st.tuples(*[st.floats(-50, 50)] * 2),
    dq0=st.tuples(*[st.floats(-100, 100)] * 2),
    tf=st.floats(1e-4, 5.0),
    log_k=st.floats(-3, 12),
    log_tau=st.floats(-6, 4),
    log_lam=st.floats(-3, 6),
)
def test_random_stress_single_steps_stay_bounded(
    mode, switching, saturation, q0, dq0, tf, log_k, log_tau, log_lam
) -> None:
    """Random gains and states on the controller alone (no plant), 50 steps each."""
    sc = paper_scenario()
    cfg = {
        "switching": switching,
        "saturation": saturation,
        "tf": tf,
        "K": (10.0**log_k,),
        "tau_max": 10.0**log_tau,
        "lambda_gains": (10.0**log_lam,) * 3,
    }
    ctrl = build_controller(mode, sc.nominal_model(), cfg)
    q, dq = np.array(q0), np.array(dq0)
    for k in range(50):
        t = k * 1e-3
        qd, dqd, ddqd = sc.reference.sample(t)
        out = ctrl.step(t, q + 0.01 * k, dq, qd, dqd, ddqd)
        assert np.isfinite(out.tau_cmd).all()
        assert np.max(np.abs(out.tau_cmd)) <= ctrl.config.tau_max
        assert all(math.isfinite(v) for v in out.scalars.values())


# --- the real controller process ----------------------------------------------------------------

NODE_STRESSES = {
    "huge_errors_tiny_tf_huge_K": (
        {"initial_q": [50.0, -50.0], "initial_dq": [100.0, -100.0]},
        {"mode": "rtvsmc", "tf": 1e-4, "K": [1e12], "saturation": "tanh", "switching": "sign"},
    ),
    "tiny_tau_max_huge_lambda": (
        {"initial_q": [-50.0, 50.0], "initial_dq": [-100.0, 100.0]},
        {"mode": "atvsmc", "tau_max": 1e-6, "lambda_gains": [1e6, 1e6, 1e6], "saturation": "clip"},
    ),
}


@pytest.mark.parametrize("case", list(NODE_STRESSES))
def test_controller_node_under_stress(ros_env, tmp_path: Path, case: str) -> None:
    """Lockstep graph for 0.5 s: every command on the wire is finite and within τmax, and the
    plant's applied effort (in /joint_states) is finite and within its clip."""
    import rclpy

    from .probes import Injector, stop_proc
    from .probes import start_node as start

    plant_ov, ctl_ov = NODE_STRESSES[case]
    from tvsmc_ros.graph import write_params

    params = write_params(
        tmp_path / "params.yaml",
        {"plant": {"duration": 0.5, **plant_ov}, "controller": ctl_ov},
    )
    tau_max = float(ctl_ov.get("tau_max", 50.0))
    rclpy.init()
    probe = Injector("stress_probe")
    procs = {n: start(n, params, ros_env, tmp_path / "logs") for n in ("trajectory", "controller")}
    try:
        # the controller's command and diagnostics publishers must be discovered by the probe
        # (besides its own injector publisher) before the 0.5 s run starts
        assert probe.spin_until(probe.controller_discovered, 30.0), "controller never discovered"
        probe.spin_for(1.0)
        procs["plant"] = start("plant", params, ros_env, tmp_path / "logs")
        ended = probe.spin_until(lambda: procs["plant"].poll() is not None, 60.0)
        assert ended, "plant never ended"
        probe.spin_for(0.3)
    finally:
        codes = {n: stop_proc(p) for n, p in procs.items()}
        probe.close()
        rclpy.try_shutdown()
    logs = "\n".join((tmp_path / "logs" / f"{n}.log").read_text()[-2000:] for n in procs)
    assert codes == {"trajectory": 0, "controller": 0, "plant": 0}, logs
    cmds = [tau for _, tau in probe.seen.commands]
    assert len(cmds) >= 500, f"{len(cmds)} commands\n{logs}"
    assert all(np.isfinite(c).all() and np.max(np.abs(c)) <= tau_max for c in cmds), logs
    efforts = [e for _, _, _, e in probe.seen.states]
    assert all(np.isfinite(e).all() and np.max(np.abs(e)) <= 50.0 for e in efforts)
    diags = [rows for _, rows in probe.seen.diags]
    assert all(np.isfinite(np.concatenate(list(r.values()))).all() for r in diags), "diag NaN"
