"""``tvsmc reproduce --short`` end to end: real graphs, one bag per run, the report."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

VERDICTS = {"reproduced", "reproduced in part", "not reproduced", "not run"}


@pytest.fixture(scope="module")
def short_report(
    tmp_path_factory: pytest.TempPathFactory, ros_env: dict[str, str]
) -> tuple[Path, subprocess.CompletedProcess[str]]:
    out = tmp_path_factory.mktemp("reproduce")
    res = subprocess.run(
        [
            sys.executable,
            "-m",
            "tvsmc_ros.tools.cli",
            "reproduce",
            "--short",
            "--duration",
            "2.5",
            "--out",
            str(out),
            "--jobs",
            "1",
        ],
        env=ros_env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    return out, res


def test_every_run_has_a_bag_and_the_report_is_written(
    short_report: tuple[Path, subprocess.CompletedProcess[str]],
) -> None:
    out, res = short_report
    assert res.returncode == 0, res.stdout[-3000:] + res.stderr[-3000:]
    runs = sorted(p.name for p in (out / "runs").iterdir() if p.is_dir())
    assert {"rtvsmc", "atvsmc", "anftsmc", "aitsmc"} <= set(runs)
    for name in runs:
        assert (out / "runs" / name / "bag" / "metadata.yaml").is_file(), name
    text = (out / "REPORT.md").read_text()
    assert "## Claims" in text and "## Table 1" in text
    assert "0.338" in text  # the paper's Table 1 values stand beside the measured ones
    assert list((out / "plots").rglob("*.png"))


def test_every_claim_has_a_verdict_and_numbers(
    short_report: tuple[Path, subprocess.CompletedProcess[str]],
) -> None:
    out, res = short_report
    assert res.returncode == 0, res.stderr[-3000:]
    data = json.loads((out / "report.json").read_text())
    keys = {c["key"] for c in data["claims"]}
    assert {
        "prescribed_time",
        "no_reaching_phase",
        "torque_limit",
        "smooth_input",
        "iae_ranking",
        "isv_ranking",
        "gravity_form",
    } <= keys
    for c in data["claims"]:
        assert c["verdict"] in VERDICTS, c
        if c["key"] in ("prescribed_time", "torque_limit", "iae_ranking", "gravity_form"):
            assert c["verdict"] != "not run", c
            assert any(ch.isdigit() for ch in c["evidence"]), c
    # the ISV comparison can never be a full reproduction: different units (NOTES.md)
    isv = next(c for c in data["claims"] if c["key"] == "isv_ranking")
    assert isv["verdict"] != "reproduced"
    assert "SI units" in isv["reason"]


def test_refuses_non_empty_output(tmp_path: Path, ros_env: dict[str, str]) -> None:
    (tmp_path / "runs" / "x").mkdir(parents=True)
    res = subprocess.run(
        [sys.executable, "-m", "tvsmc_ros.tools.cli", "reproduce", "--out", str(tmp_path)],
        env=ros_env,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert res.returncode == 2
    assert "not empty" in res.stderr


def test_a_failed_run_is_retried_and_each_attempt_kept(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The retry loop of _run_all with real child processes standing in for `tvsmc run`: "a"
    fails once then succeeds, "b" always fails; attempts are moved aside, never lost."""
    from types import SimpleNamespace

    from tvsmc_ros.tools import reproduce

    calls: dict[str, int] = {}

    def launch(e: SimpleNamespace, out: Path, duration: float) -> subprocess.Popen[bytes]:
        calls[e.name] = calls.get(e.name, 0) + 1
        fail = e.name == "b" or calls[e.name] == 1
        (out / "runs" / e.name).mkdir(parents=True)
        log = open(out / "runs" / f"{e.name}.log", "wb")  # noqa: SIM115 - child owns it
        code = f"print('attempt {calls[e.name]}'); raise SystemExit({1 if fail else 0})"
        return subprocess.Popen([sys.executable, "-c", code], stdout=log, stderr=log)

    monkeypatch.setattr(reproduce, "_launch", launch)
    exps = [SimpleNamespace(name="a"), SimpleNamespace(name="b")]
    failures, retried = reproduce._run_all(exps, tmp_path, 1.0, jobs=2, retries=1)  # type: ignore[arg-type]
    assert calls == {"a": 2, "b": 2}
    assert set(failures) == {"b"} and "attempt 2" in failures["b"]
    assert set(retried) == {"a", "b"}
    assert all(len(w) == 1 and "exit 1" in w[0] for w in retried.values())
    runs = tmp_path / "runs"
    assert (runs / "a.attempt1").is_dir() and (runs / "a").is_dir()
    assert "attempt 1" in (runs / "a.attempt1.log").read_text()
    assert "attempt 2" in (runs / "a.log").read_text()
