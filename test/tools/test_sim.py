"""``tvsmc sim``: options, table/JSON/CSV output and one-line errors, run as real processes.

The subprocess tests go through the dispatcher (``python -m tvsmc_ros.tools.cli sim ...``);
the many bad-value cases also run in-process through ``main(argv)`` to keep the suite fast.
"""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from dataclasses import fields
from pathlib import Path

import pytest

from tvsmc_ros.core.controllers.tvsmc import TVSMCConfig
from tvsmc_ros.tools import sim

REPO = Path(__file__).resolve().parents[2]


def _tvsmc(env: dict[str, str], *args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "tvsmc_ros.tools.cli", "sim", *args],
        cwd=REPO,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )


def test_default_table(ros_env: dict[str, str]) -> None:
    res = _tvsmc(ros_env, "--duration", "1.5")
    assert res.returncode == 0, res.stderr
    out = res.stdout
    assert "RTVSMC on the 'paper' scenario" in out and "gravity printed" in out
    for label in (
        "IAE",
        "ISV",
        "over [0, 1.499] s",
        "|e1| < 0.01 rad from",
        "|e1| < 0.001 rad from",
        "max |e1| after tf",
        "peak |τ_cmd|",
        "fraction saturated",
        "joint 1",
        "joint 2",
    ):
        assert label in out, label
    assert res.stderr == ""


def test_json_with_options(ros_env: dict[str, str], tmp_path: Path) -> None:
    path = tmp_path / "run.csv"
    # tf = 1.5 s: with τmax = 50 N m a shorter tf is infeasible for this arm (tf = 0.8 s
    # leaves |e1| ~ 0.1 rad after tf: the torque saturates for most of the manoeuvre)
    res = _tvsmc(
        ros_env,
        "--controller",
        "atvsmc",
        "--tf",
        "1.5",
        "--K",
        "100",
        "110",
        "--switching",
        "sign",
        "--saturation",
        "tanh",
        "--lambda-gains",
        "0.1",
        "0.1",
        "0.1",
        "--duration",
        "2.2",
        "--window",
        "0",
        "2",
        "--q0",
        "1.1",
        "1.4",
        "--json",
        "--csv",
        str(path),
    )
    assert res.returncode == 0, res.stderr
    doc = json.loads(res.stdout)
    cfg = doc["controller"]["config"]
    assert doc["controller"]["mode"] == "atvsmc"
    assert cfg["tf"] == 1.5 and cfg["K"] == [100.0, 110.0] and cfg["switching"] == "sign"
    assert cfg["saturation"] == "tanh" and cfg["lambda_gains"] == [0.1, 0.1, 0.1]
    assert cfg["d_hat_max"] is None  # inf is not JSON: null
    assert doc["scenario"]["q0"] == [1.1, 1.4] and doc["scenario"]["name"] == "paper"
    m = doc["metrics"]
    assert m["window"] == [0.0, 2.0] and m["tf"] == 1.5
    assert max(m["max_e1_after_tf"]) < 1e-3
    assert all(0.0 < x < 1.5 for x in m["settle_time"]["0.01"])
    assert all(p <= 50.0 for p in m["peak_tau"])
    assert set(m) >= {"iae", "isv", "saturated_fraction", "units"}
    with path.open() as fh:
        rows = list(csv.reader(fh))
    header = rows[0]
    assert header[:3] == ["t", "q_1", "q_2"] and "tau_cmd_2" in header and "d0" in header
    assert len(rows) == 1 + 2200
    assert float(rows[1][0]) == 0.0 and float(rows[-1][0]) == pytest.approx(2.199)
    e1 = header.index("e1_1")
    assert float(rows[1][e1]) == pytest.approx(0.8 + 0.1, abs=1e-12)


def test_ideal_scenario_defaults_and_overrides(ros_env: dict[str, str]) -> None:
    res = _tvsmc(ros_env, "--scenario", "ideal", "--duration", "1.1", "--json")
    assert res.returncode == 0, res.stderr
    doc = json.loads(res.stdout)
    assert doc["scenario"]["plant_factor"] == 1.0 and doc["scenario"]["disturbance_scale"] == 0
    assert doc["scenario"]["effort_limit"] is None  # inf: no actuator clip
    cfg = doc["controller"]["config"]
    assert cfg["saturation"] == "none" and cfg["d_bounds"] == [0.0, 0.0, 0.0]
    assert max(doc["metrics"]["max_e1_after_tf"]) < 1e-6


@pytest.mark.parametrize(
    ("args", "expected"),
    [
        (["--rho", "1.5"], "rho=1.5 refused: must lie in the open interval (0, 1)"),
        (["--n", "5", "--p", "4"], "p=4.0 refused: must be > n - 1 = 4"),
        (["--tau-max", "nan"], "tau_max=nan refused"),
        (["--K", "-1"], "K[0]=-1.0 refused: must be > 0"),
        (["--K", "1", "2", "3"], "K=[1.0, 2.0, 3.0] refused: must have 1 or 2 entries"),
        (["--d-bounds", "1", "2"], "d_bounds=(1.0, 2.0) refused: must have 3 entries"),
        (["--switching", "tanh"], "switching='tanh' refused: must be one of sign, fsat"),
        (["--saturation", "hard"], "saturation='hard' refused"),
        (["--delta", "0"], "delta=0.0 refused: must lie in (0, 1]"),
        (["--gravity-form", "flat"], "gravity_form='flat' refused"),
        (["--plant-step", "3e-4"], "plant_step=0.0003 refused: must divide control_period"),
        (["--q0", "1"], "q0=(1.0,) refused: must have 2 entries"),
        (["--duration", "-1"], "duration=-1.0 refused: must be > 0"),
        (["--window", "0", "99"], "window (0, 99) s lies outside the data"),
        (["--tf", "abc"], "argument --tf: not a number: 'abc'"),
        (["--controller", "pid"], "argument --controller: invalid choice: 'pid'"),
        (["--bogus"], "unrecognized arguments: --bogus"),
        (["ideal", "--scenario", "paper"], "two scenarios given: ideal and paper"),
        (["--scenario", "moon"], "argument --scenario: invalid choice: 'moon'"),
    ],
)
def test_bad_values_one_line_exit_2(
    args: list[str], expected: str, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = args if args[0] == "--duration" else [*args, "--duration", "0.05"]
    assert _main(argv) == 2
    err = capsys.readouterr().err
    assert expected in err, err
    assert err.count("\n") == 1 and err.startswith("tvsmc sim: ")
    assert "Traceback" not in err


def _main(argv: list[str]) -> int:
    """``sim.main`` with argparse's SystemExit turned into its status."""
    try:
        return sim.main(argv)
    except SystemExit as exc:
        return int(exc.code or 0)


def test_bad_value_in_a_real_process(ros_env: dict[str, str]) -> None:
    for args in (["--rho", "1.5"], ["--epsilon", "abc"]):
        res = _tvsmc(ros_env, *args)
        assert res.returncode == 2
        assert res.stderr.count("\n") == 1 and "Traceback" not in res.stderr, res.stderr
        assert res.stdout == ""
    assert "rho=1.5 refused" in _tvsmc(ros_env, "--rho", "1.5").stderr


def test_unwritable_csv_exits_1(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rc = sim.main(["--duration", "0.05", "--csv", str(tmp_path / "missing" / "x.csv")])
    err = capsys.readouterr().err
    assert rc == 1 and "cannot write" in err and err.count("\n") == 1


def test_every_controller_option_is_settable() -> None:
    assert set(sim.CONTROLLER_OPTIONS.values()) == {f.name for f in fields(TVSMCConfig)}
    parser = sim.build_parser()
    dests = {a.dest for a in parser._actions}
    assert set(sim.CONTROLLER_OPTIONS) | set(sim.SCENARIO_OPTIONS) <= dests
    for flag in (
        "--controller",
        "--tf",
        "--n",
        "--p",
        "--delta",
        "--K",
        "--eta",
        "--d-bounds",
        "--lambda-gains",
        "--switching",
        "--epsilon",
        "--rho",
        "--saturation",
        "--tau-max",
        "--gravity-form",
        "--plant-factor",
        "--disturbance-scale",
        "--duration",
        "--control-period",
        "--plant-step",
        "--q0",
        "--dq0",
        "--window",
        "--json",
        "--csv",
    ):
        assert flag in parser._option_string_actions, flag


def test_options_reach_the_scenario_and_controller() -> None:
    args = sim.build_parser().parse_args(
        [
            "--scenario",
            "paper",
            "--gravity-form",
            "physical",
            "--plant-factor",
            "1.1",
            "--disturbance-scale",
            "0.5",
            "--control-period",
            "0.002",
            "--plant-step",
            "0.0005",
            "--dq0",
            "0",
            "0",
            "--effort-limit",
            "80",
            "--eta",
            "0.7",
            "--epsilon",
            "0.2",
            "--inverse-norm",
            "frobenius",
            "--d-hat-max",
            "9",
            "--d-hat-init",
            "1",
            "1",
            "1",
            "--adapt-dt-max",
            "0.01",
            "--n",
            "3",
            "--p",
            "3",
        ]
    )
    args.scenario = args.scenario_flag
    scenario, ctrl = sim.make_run(args)
    assert scenario.gravity_form == "physical" and scenario.plant_factor == 1.1
    assert scenario.disturbance_scale == 0.5 and scenario.period_ns == 2_000_000
    assert scenario.step_ns == 500_000 and scenario.dq0 == (0.0, 0.0)
    assert scenario.effort_limit == 80.0
    cfg = TVSMCConfig.from_mapping(ctrl)
    assert (cfg.eta, cfg.epsilon, cfg.inverse_norm, cfg.d_hat_max) == (0.7, 0.2, "frobenius", 9.0)
    assert cfg.d_hat_init == (1.0, 1.0, 1.0) and cfg.adapt_dt_max == 0.01 and cfg.n == 3.0
