"""``tvsmc sweep``: outputs, determinism across block splits and Dask, one-line usage errors."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tvsmc_ros.tools import sweep

SMALL = ["--runs", "6", "--duration", "0.3", "--tf", "0.2", "--seed", "3"]


def _json(capsys: pytest.CaptureFixture[str], argv: list[str]) -> dict:
    assert sweep.main(argv + ["--json"]) == 0
    return json.loads(capsys.readouterr().out)


def test_no_dask_run_writes_summary_and_figures(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "sw"
    assert sweep.main(SMALL + ["--no-dask", "--controllers", "rtvsmc,ctpd", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "rtvsmc" in text and "ctpd" in text and "met tf" in text
    s = json.loads((out / "summary.json").read_text())
    assert set(s["controllers"]) == {"rtvsmc", "ctpd"}
    assert s["spec"]["n_runs"] == 6 and s["tf"] == 0.2 and s["tol"] == 0.01
    assert s["execution"]["dask"] is False
    for name in s["figures"]:
        assert (out / name).read_bytes()[:4] == b"\x89PNG"
    assert len(s["figures"]) == 3


def test_same_seed_same_results_whatever_the_blocks_and_dask(
    capsys: pytest.CaptureFixture[str],
) -> None:
    base = SMALL + ["--controllers", "atvsmc", "aitsmc"]
    a = _json(capsys, base + ["--no-dask", "--blocks", "1"])
    b = _json(capsys, base + ["--no-dask", "--blocks", "4"])
    c = _json(capsys, base + ["--workers", "1", "--blocks", "3"])
    assert a["controllers"] == b["controllers"] == c["controllers"]
    assert c["execution"]["dask"] is True and c["execution"]["scheduler"] == "local"
    d = _json(capsys, SMALL[:-1] + ["4", "--controllers", "atvsmc", "--no-dask"])
    assert d["controllers"]["atvsmc"] != a["controllers"]["atvsmc"]


def test_existing_scheduler_is_used(capsys: pytest.CaptureFixture[str]) -> None:
    from tvsmc_ros.sweep.cluster import dask_client

    base = SMALL + ["--controllers", "ctpd", "rtvsmc"]
    a = _json(capsys, base + ["--no-dask"])
    with dask_client(None, workers=1) as client:
        addr = client.scheduler.address
        b = _json(capsys, base + ["--scheduler", addr, "--blocks", "2"])
        prefixes = client.run_on_scheduler(
            lambda dask_scheduler: list(dask_scheduler.task_prefixes)
        )
    assert "run_block" in prefixes  # the blocks went through that scheduler
    assert b["execution"]["scheduler"] == addr and b["execution"]["workers"] is None
    assert a["controllers"] == b["controllers"]


def test_uncertainty_options_reach_the_samples(capsys: pytest.CaptureFixture[str]) -> None:
    s = _json(
        capsys,
        SMALL
        + [
            "--no-dask",
            "--controllers",
            "rtvsmc",
            "--mass-uncertainty",
            "35",
            "--disturbance-range",
            "0.5",
            "0.75",
            "--q0-spread",
            "0.05",
            "--dq0-spread",
            "0.2",
            "--tol",
            "0.02",
            "--gravity-form",
            "physical",
        ],
    )
    sp = s["spec"]
    assert sp["mass_uncertainty"] == 35.0 and sp["disturbance_range"] == [0.5, 0.75]
    assert sp["q0_spread"] == 0.05 and sp["dq0_spread"] == 0.2 and s["tol"] == 0.02
    assert sp["gravity_form"] == "physical"


@pytest.mark.parametrize(
    "argv",
    [
        ["--runs", "0"],
        ["--runs", "x"],
        ["--controllers", "lqr"],
        ["--controllers", "rtvsmc,rtvsmc"],
        ["--mass-uncertainty", "120"],
        ["--disturbance-range", "2", "1"],
        ["--disturbance-range", "1"],
        ["--q0-spread", "-1"],
        ["--duration", "0"],
        ["--tf", "0"],
        ["--tf", "inf"],
        ["--tol", "nan"],
        ["--tol", "-1e-3"],
        ["--seed", "-2"],
        ["--blocks", "0"],
        ["--workers", "0"],
        ["--scheduler", "localhost"],
        ["--no-dask", "--scheduler", "tcp://127.0.0.1:8786"],
        ["--bogus"],
    ],
)
def test_bad_options_give_one_line_and_exit_2(
    argv: list[str], capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as exc:
        sweep.main(argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert err.startswith("tvsmc sweep: error: ") and err.count("\n") == 1, err


def test_dispatcher_runs_the_subcommand(capsys: pytest.CaptureFixture[str]) -> None:
    from tvsmc_ros.tools import cli

    assert (
        cli.main(
            [
                "sweep",
                "--runs",
                "2",
                "--duration",
                "0.05",
                "--tf",
                "0.02",
                "--no-dask",
                "--controllers",
                "ctpd",
            ]
        )
        == 0
    )
    assert "ctpd" in capsys.readouterr().out
