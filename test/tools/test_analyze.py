"""``tvsmc analyze`` as a subprocess: JSON output and hostile inputs (tvsmc_ros.tools.analyze)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from bag_factory import (
    F64MA,
    experiment_messages,
    make_experiment,
    multi_array,
    write_mcap_ros2_file,
    write_rosbags_bag,
)

from tvsmc_ros.core.metrics import compute_metrics

REPO = Path(__file__).resolve().parents[2]


def _run(*args: str) -> subprocess.CompletedProcess[str]:
    env = {"PYTHONPATH": str(REPO), "PATH": "/usr/bin:/bin", "MPLBACKEND": "Agg"}
    return subprocess.run(
        [sys.executable, "-m", "tvsmc_ros.tools.cli", "analyze", *args],
        capture_output=True,
        text=True,
        timeout=60,
        env=env,
        cwd=REPO,
    )


@pytest.fixture(scope="module")
def exp():
    return make_experiment(steps=300)


@pytest.fixture(scope="module")
def bags(exp, tmp_path_factory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("cli")
    msgs = experiment_messages(exp)
    good = write_mcap_ros2_file(root / "good.mcap", msgs, chunk_size=4096)
    data = good.read_bytes()
    (root / "empty.mcap").write_bytes(b"")
    (root / "text.mcap").write_text("not a bag\n")
    (root / "cut.mcap").write_bytes(data[: len(data) // 2])
    flipped = bytearray(data)
    flipped[len(data) // 2] ^= 0x08
    (root / "flip.mcap").write_bytes(bytes(flipped))
    wrong = [("/joint_states", F64MA, 1, multi_array([("x", 1, 1)], [1.0]))]
    return {
        "good": good,
        "rosbags": write_rosbags_bag(root / "rb", msgs),
        "empty": root / "empty.mcap",
        "text": root / "text.mcap",
        "cut": root / "cut.mcap",
        "flip": root / "flip.mcap",
        "wrong": write_rosbags_bag(root / "wrong", wrong),
        "missing": root / "does-not-exist",
    }


def test_json_of_two_bags(exp, bags) -> None:
    res = _run(
        str(bags["good"]),
        str(bags["rosbags"]),
        "--json",
        "--window",
        "0.05",
        "0.25",
        "--labels",
        "one",
        "two",
    )
    assert res.returncode == 0, res.stderr
    doc = json.loads(res.stdout)
    expect = compute_metrics(
        exp.t,
        exp.diag["e1"],
        exp.diag["tau_cmd"],
        tf=1.0,
        tau_max=50.0,
        window=(0.05, 0.25),
        saturated=exp.diag["saturated"],
    ).to_dict()
    assert [b["label"] for b in doc["bags"]] == ["one", "two"]
    for b in doc["bags"]:
        assert b["metrics"] == expect
        assert b["window_manoeuvre_s"] == pytest.approx([0.05, 0.25])
        assert b["estimates"]["d0"] == pytest.approx([0.1 * 0.299] * 2)
    assert doc["plots"] == []


def test_table_output_states_window(bags) -> None:
    res = _run(str(bags["good"]))
    assert res.returncode == 0, res.stderr
    assert "atvsmc" in res.stdout and "window t-t0" in res.stdout


@pytest.mark.parametrize("kind", ["empty", "text", "cut", "flip", "wrong", "missing"])
def test_hostile_input_one_line_error_exit_1(bags, kind, tmp_path) -> None:
    out = tmp_path / "plots"
    out.mkdir()
    keep = out / "good_positions.png"
    keep.write_bytes(b"previous figure")
    res = _run(str(bags["good"]), str(bags[kind]), "--plots", str(out))
    assert res.returncode == 1, (res.stdout, res.stderr)
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("tvsmc analyze: error: ")
    assert "Traceback" not in res.stderr and res.stdout == ""
    assert keep.read_bytes() == b"previous figure"  # nothing written over existing output


def test_labels_must_match_bags(bags) -> None:
    res = _run(str(bags["good"]), "--labels", "a", "b")
    assert res.returncode == 2 and "--labels needs 1" in res.stderr
