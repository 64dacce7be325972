"""The controller node's runtime parameters, ~/rearm service and bumpless mode switches.

A lockstep graph (plant, trajectory, controller as processes) runs the paper scenario without
end; the test changes parameters through the standard parameter services (what ``ros2 param
set`` calls) and reads the effect in ``/tvsmc/diagnostics``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from std_srvs.srv import Trigger

from .ros_probe import Probe, logs, start_graph

H_NS = 1_000_000
S = 1_000_000_000

# (parameters, atomic?, words the refusal reason must contain)
INVALID = [
    ({"tf": "two"}, False, "type"),
    ({"K": 5}, False, "type"),
    ({"tf": math.nan}, False, "tf"),
    ({"tf": math.inf}, False, "finite"),
    ({"tf": 0.0}, False, "> 0"),
    ({"tf": -1.0}, False, "tf"),
    ({"p": 3.0}, False, "n - 1"),
    ({"n": 7.0}, False, "n - 1"),
    ({"K": [-5.0]}, False, "K[0]"),
    ({"eta": 0.0}, False, "eta"),
    ({"rho": 1.0}, False, "rho"),
    ({"rho": 1.5}, False, "rho"),
    ({"tau_max": 0.0}, False, "tau_max"),
    ({"mode": "pid"}, False, "mode"),
    ({"saturation": "hard"}, False, "saturation"),
    ({"switching": "relay"}, False, "switching"),
    ({"tf": 2.0, "eta": -1.0}, True, "eta"),
    ({"ctpd.Kp": [-1.0]}, False, "ctpd.Kp"),
]
WATCHED = [
    "tf",
    "K",
    "p",
    "n",
    "eta",
    "rho",
    "tau_max",
    "mode",
    "saturation",
    "switching",
    "ctpd.Kp",
]


@pytest.fixture(scope="module")
def graph(rclpy_context, ros_env, tmp_path_factory):
    g = start_graph(tmp_path_factory.mktemp("ctl"), ros_env, {"plant": {"duration": 0.0}})
    probe = Probe("test_probe_ctl")
    yield g, probe
    codes = g.stop()
    probe.close()
    assert codes == {"plant": 0, "trajectory": 0, "controller": 0}, logs(g)


def _latest(probe: Probe) -> int:
    return max(probe.data.diags) if probe.data.diags else -1


def _wait_stamp(graph, t_ns: int, timeout: float = 60.0) -> None:
    g, probe = graph
    assert probe.spin_until(lambda: _latest(probe) >= t_ns, timeout), (
        f"diagnostics never reached t={t_ns} ns (latest {_latest(probe)})\n" + logs(g)
    )


def _rearm_after(probe: Probe, t_ns: int) -> int:
    """First stamp > t_ns whose t_manoeuvre is 0 (a re-arm)."""
    for t in sorted(probe.data.diags):
        if t > t_ns and probe.data.diags[t]["t_manoeuvre"][0] == 0.0:
            return t
    raise AssertionError(f"no re-arm after t={t_ns} ns")


def _max_e1(probe: Probe, start: int, end: int) -> float:
    vals = [np.max(np.abs(d["e1"])) for t, d in probe.data.diags.items() if start <= t < end]
    assert len(vals) > 0.8 * (end - start) / H_NS, f"too few samples in [{start}, {end})"
    return float(max(vals))


def test_invalid_values_are_refused_with_the_reason_and_change_nothing(graph):
    g, probe = graph
    _wait_stamp(graph, int(1.2 * S))
    before = probe.get_parameters("controller", WATCHED)
    t_before = _latest(probe)
    for params, atomic, words in INVALID:
        results = probe.set_parameters("controller", params, atomic=atomic)
        assert results, params
        for res in results:
            assert not res.successful, f"{params} was accepted"
            assert res.reason and words in res.reason, f"{params}: reason {res.reason!r}"
    assert probe.get_parameters("controller", WATCHED) == before
    _wait_stamp(graph, t_before + 100 * H_NS)  # the run continues
    last = probe.data.diags[_latest(probe)]
    assert last["tf"][0] == 1.0 and last["tau_max"][0] == 50.0
    # No re-arm happened: t_manoeuvre is still the time since the start.
    assert last["t_manoeuvre"][0] == pytest.approx(_latest(probe) / S, abs=1e-12)


def test_valid_tf_change_rearms_and_the_new_tf_is_met(graph):
    g, probe = graph
    _wait_stamp(graph, int(1.5 * S))
    t_set = _latest(probe)
    (res,) = probe.set_parameters("controller", {"tf": 0.5})
    assert res.successful, res.reason
    assert probe.get_parameters("controller", ["tf"]) == {"tf": 0.5}
    _wait_stamp(graph, t_set + int(0.3 * S))
    t_change = _rearm_after(probe, t_set)
    assert probe.data.diags[t_change]["tf"][0] == 0.5
    _wait_stamp(graph, t_change + int(1.2 * S))
    assert _max_e1(probe, t_change + int(0.5 * S), t_change + int(1.2 * S)) < 1e-2


def test_rearm_service_rearms_from_the_current_state(graph):
    g, probe = graph
    t_call = _latest(probe)
    resp = probe.call(Trigger, "/controller/rearm", Trigger.Request())
    assert resp.success, resp.message
    _wait_stamp(graph, t_call + int(0.2 * S))
    t_rearm = _rearm_after(probe, t_call)
    rows = probe.data.diags[t_rearm]
    # Re-armed at the current state: s = 0 at t0 (A from the current errors, eq 14).
    assert np.max(np.abs(rows["s"])) <= 1e-12
    tf = rows["tf"][0]
    _wait_stamp(graph, t_rearm + int((tf + 0.5) * S))
    assert _max_e1(probe, t_rearm + int(tf * S), t_rearm + int((tf + 0.5) * S)) < 1e-2


def _switch_stamp(probe: Probe, mode: str, after: int) -> int:
    for t in sorted(probe.data.diag_modes):
        if t > after and probe.data.diag_modes[t] == mode:
            return t
    raise AssertionError(f"no diagnostics in mode {mode} after {after}")


def test_switch_to_atvsmc_is_bumpless_and_estimates_are_carried_back(graph):
    g, probe = graph
    t_set = _latest(probe)
    (res,) = probe.set_parameters("controller", {"mode": "atvsmc"})
    assert res.successful, res.reason
    _wait_stamp(graph, t_set + int(0.5 * S))
    t_sw = _switch_stamp(probe, "atvsmc", t_set)
    _wait_stamp(graph, t_sw + 201 * H_NS)
    taus = {t: d["tau_cmd"] for t, d in probe.data.diags.items()}
    # Normal step-to-step change: the largest over 200 steps on each side of the switch. The
    # 100 Hz disturbance makes it periodic, so the switch step may tie with it: 10 % margin
    # (re-arming to s = 0 instead gives 1.3-4 N m against about 0.3 N m here).
    around = [
        t
        for t in range(t_sw - 200 * H_NS, t_sw + 201 * H_NS, H_NS)
        if t != t_sw and t in taus and t - H_NS in taus
    ]
    assert len(around) > 300
    normal = max(float(np.max(np.abs(taus[t] - taus[t - H_NS]))) for t in around)
    jump = float(np.max(np.abs(taus[t_sw] - taus[t_sw - H_NS])))
    assert jump <= 1.1 * normal, f"torque jump {jump} N m at the switch vs normal {normal} N m"
    rows = probe.data.diags[t_sw]
    assert [rows[f"d{i}"][0] for i in range(3)] == [9.5, 2.2, 2.8]  # d̂ starts at d
    assert rows["t_manoeuvre"][0] > 0.0  # the manoeuvre (surface) was kept, not re-armed
    # Away to rtvsmc and back: the adaptive estimates continue where they stopped.
    _wait_stamp(graph, t_sw + int(0.3 * S))
    t_away = _latest(probe)
    (res,) = probe.set_parameters("controller", {"mode": "rtvsmc"})
    assert res.successful, res.reason
    _wait_stamp(graph, t_away + int(0.2 * S))
    t_r = _switch_stamp(probe, "rtvsmc", t_away)
    last_a = max(t for t, m in probe.data.diag_modes.items() if m == "atvsmc" and t < t_r)
    d_last = [probe.data.diags[last_a][f"d{i}"][0] for i in range(3)]
    assert max(d_last) > 0.0, "the estimates never moved"
    t_back = _latest(probe)
    (res,) = probe.set_parameters("controller", {"mode": "atvsmc"})
    assert res.successful, res.reason
    _wait_stamp(graph, t_back + int(0.2 * S))
    t_a2 = _switch_stamp(probe, "atvsmc", t_back)
    d_again = [probe.data.diags[t_a2][f"d{i}"][0] for i in range(3)]
    assert d_again == d_last
    _wait_stamp(graph, t_a2 + int(1.3 * S))
    assert _max_e1(probe, t_a2 + int(1.0 * S), t_a2 + int(1.3 * S)) < 1e-2
