"""The three nodes in separate processes over real DDS, against the offline simulator.

One lockstep run of the paper scenario (3 simulated s) is compared stamp by stamp with
``tvsmc_ros.core.simulation.run`` (same parameters): |Δq| <= 1e-9 rad everywhere (expected
bit-identical) and |e1| < 1e-2 rad after tf. A second run must give bit-identical values. The
running nodes are also used to check that config/params.yaml declares exactly their parameters.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import yaml
from std_srvs.srv import Trigger

from tvsmc_ros.core.simulation import paper_scenario, run
from tvsmc_ros.graph import DEFAULT_PARAMS, NODES, Graph, load_params

from .ros_probe import Probe, logs, start_graph

DURATION = 3.0
H_NS = 1_000_000


def _flatten(d: dict, prefix: str = "") -> set[str]:
    out: set[str] = set()
    for k, v in d.items():
        name = f"{prefix}{k}"
        out |= _flatten(v, name + ".") if isinstance(v, dict) else {name}
    return out


def _lockstep_run(tmp: Path, env: dict[str, str], check_params: bool = False) -> tuple:
    graph = start_graph(tmp, env, {"plant": {"duration": DURATION, "wait_for_start": True}})
    probe = Probe()
    declared: dict[str, list[str]] = {}
    try:
        # Step 0 only once this probe listens (as `tvsmc run` does for the recorder).
        matched = probe.spin_until(
            lambda: (
                probe.node.count_publishers("/joint_states") > 0
                and probe.node.count_publishers("/tvsmc/diagnostics") > 0
            ),
            timeout=60.0,
        )
        assert matched, "graph did not come up\n" + logs(graph)
        probe.spin_until(lambda: False, timeout=0.3)
        assert probe.call(Trigger, "/plant/start", Trigger.Request()).success
        n_final = int(round(DURATION * 1e9 / H_NS)) * H_NS
        ok = probe.spin_until(lambda: n_final in probe.data.states, timeout=90.0)
        assert ok, "plant never published the final state\n" + logs(graph)
        if check_params:
            for node in ("trajectory", "controller"):
                declared[node] = probe.list_parameters(node)
        assert graph.wait("plant", timeout=30.0) == 0, logs(graph)
        probe.spin_until(lambda: False, timeout=0.3)  # late diagnostics
    finally:
        codes = graph.stop()
        probe.close()
    assert codes["plant"] == 0 and codes["trajectory"] == 0 and codes["controller"] == 0, (
        f"exit codes {codes}\n" + logs(graph)
    )
    return probe.data, declared, graph


@pytest.fixture(scope="module")
def runs(rclpy_context, ros_env, tmp_path_factory):
    first = _lockstep_run(tmp_path_factory.mktemp("run1"), ros_env, check_params=True)
    second = _lockstep_run(tmp_path_factory.mktemp("run2"), ros_env)
    return first, second


@pytest.fixture(scope="module")
def offline():
    return run("rtvsmc", paper_scenario(duration=DURATION))


def test_lockstep_matches_the_offline_simulation(runs, offline):
    data = runs[0][0]
    stamps = sorted(data.states)
    n = len(offline.t)
    assert len(stamps) >= 0.9 * (n + 1), f"only {len(stamps)} of {n + 1} states received"
    worst = 0.0
    for t_ns in stamps:
        k = t_ns // H_NS
        assert t_ns == k * H_NS, f"stamp {t_ns} is off the grid"
        q, dq, effort = data.states[t_ns]
        q_ref = offline.q[k] if k < n else offline.q_final
        dq_ref = offline.dq[k] if k < n else offline.dq_final
        worst = max(worst, float(np.max(np.abs(q - q_ref))))
        assert np.max(np.abs(q - q_ref)) <= 1e-9, f"q differs at t={t_ns} ns"
        assert np.max(np.abs(dq - dq_ref)) <= 1e-9, f"dq differs at t={t_ns} ns"
        if 0 < k <= n:
            assert np.array_equal(effort, offline.tau_applied[k - 1]), f"effort at {t_ns}"
        if k == 0:
            assert np.array_equal(effort, np.zeros(2))
    assert worst == 0.0, f"not bit-identical: worst |dq| {worst}"
    assert DURATION * 1e9 in {float(s) for s in stamps}, "final state t_N missing"


def test_lockstep_tracks_after_tf(runs):
    data = runs[0][0]
    late = [d for t, d in data.diags.items() if t >= 1_000_000_000]
    assert len(late) > 1500
    worst = max(float(np.max(np.abs(d["e1"]))) for d in late)
    assert worst < 1e-2, f"|e1| after tf reaches {worst}"
    modes = set(runs[0][0].diag_modes.values())
    assert modes == {"rtvsmc"}


def test_diagnostics_fields_match_the_architecture(runs, offline):
    data = runs[0][0]
    t_ns = sorted(data.diags)[10]
    rows = data.diags[t_ns]
    for name in (
        "e1",
        "e2",
        "s",
        "z",
        "tau_unsat",
        "tau_cmd",
        "saturated",
        "t_manoeuvre",
        "tf",
        "tau_max",
        "delta",
        "d0",
        "d1",
        "d2",
        "rejected_inputs",
        "safe_hold",
    ):
        assert name in rows, f"diagnostics lack {name}"
    k = t_ns // H_NS
    assert np.array_equal(rows["tau_cmd"], offline.tau_cmd[k])
    assert np.array_equal(rows["e1"], offline.e1[k])
    assert rows["tf"][0] == 1.0 and rows["tau_max"][0] == 50.0
    assert rows["rejected_inputs"][0] == 0.0 and rows["safe_hold"][0] == 0.0


def test_two_lockstep_runs_are_bit_identical(runs):
    a, b = runs[0][0], runs[1][0]
    common = sorted(set(a.states) & set(b.states))
    assert len(common) >= 0.9 * DURATION * 1e9 / H_NS
    for t_ns in common:
        for x, y in zip(a.states[t_ns], b.states[t_ns], strict=True):
            assert np.array_equal(x, y), f"runs differ at t={t_ns} ns"


def test_params_yaml_declares_exactly_the_node_parameters(runs):
    declared = runs[0][1]
    yaml_params = {
        node: _flatten(sec["ros__parameters"]) for node, sec in load_params(DEFAULT_PARAMS).items()
    }
    assert set(yaml_params) == set(NODES)
    for node, names in declared.items():
        ours = set(names) - {"use_sim_time", "start_type_description_service"}
        assert ours == yaml_params[node] - {"use_sim_time"}, node
        assert "use_sim_time" in yaml_params[node]


def test_plant_parameters_match_params_yaml(rclpy_context, ros_env, tmp_path):
    # The plant waits for a controller, so it stays up while its parameters are listed.
    graph: Graph = start_graph(tmp_path, ros_env, {}, nodes=("plant",))
    probe = Probe("test_probe_params")
    try:
        names = set(probe.list_parameters("plant"))
        values = probe.get_parameters(
            "plant", ["effort_limit", "disturbance.scale", "joint_names", "use_sim_time"]
        )
    finally:
        codes = graph.stop()
        probe.close()
    assert codes["plant"] == 0, logs(graph)
    yaml_names = _flatten(load_params(DEFAULT_PARAMS)["plant"]["ros__parameters"])
    assert names - {"start_type_description_service"} == yaml_names
    assert values == {
        "effort_limit": 50.0,
        "disturbance.scale": 1.0,
        "joint_names": ["joint1", "joint2"],
        "use_sim_time": True,
    }


def test_launch_file_compiles_and_names_the_params_file():
    import py_compile

    launch = Path(__file__).resolve().parents[2] / "launch" / "tvsmc.launch.py"
    py_compile.compile(str(launch), doraise=True)
    text = launch.read_text()
    assert "params.yaml" in text and all(f'"{n}"' in text for n in NODES)


def test_params_yaml_loads_as_ros_parameters():
    data = yaml.safe_load(DEFAULT_PARAMS.read_text())
    assert data["controller"]["ros__parameters"]["d_hat_max"] == math.inf


def test_params_yaml_holds_the_config_defaults():
    from tvsmc_ros.nodes.params import default_config_parameters

    section = load_params(DEFAULT_PARAMS)["controller"]["ros__parameters"]
    flat: dict = {}

    def walk(d: dict, prefix: str = "") -> None:
        for k, v in d.items():
            if isinstance(v, dict):
                walk(v, f"{prefix}{k}.")
            else:
                flat[prefix + k] = v

    walk(section)
    for name, default in default_config_parameters().items():
        assert flat[name] == default, name
