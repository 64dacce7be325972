"""Parameters YAML files with wrong types or a broken structure, given to ``tvsmc run --params``
and to each node through ``--ros-args --params-file``: one clear line on stderr naming the
problem, a non-zero exit, no traceback, no hang, no output written over existing files."""

from __future__ import annotations

from pathlib import Path

import pytest

from .probes import node_run as run_node
from .probes import one_line_failure, sentinel_dir, snapshot, tvsmc

# (node, YAML text of the file, word the error line must contain)
NODE_CASES = [
    ("controller", "controller:\n  ros__parameters:\n    tf: two\n", "tf"),
    ("controller", "controller:\n  ros__parameters:\n    K: 5\n", "K"),
    ("controller", "controller:\n  ros__parameters:\n    joint_names: 5\n", "joint_names"),
    ("controller", "controller:\n  ros__parameters:\n    mode: 7\n", "mode"),
    ("controller", "controller:\n  ros__parameters:\n    tf: -1.0\n", "tf"),
    ("controller", "controller:\n  ros__parameters:\n    state_timeout: [1, 2]\n", "state_timeout"),
    ("plant", "plant:\n  ros__parameters:\n    control_period: fast\n", "control_period"),
    ("plant", "plant:\n  ros__parameters:\n    initial_q: up\n", "initial_q"),
    ("plant", "plant:\n  ros__parameters:\n    initial_q: [1.0, .nan]\n", "initial_q"),
    ("plant", "plant:\n  ros__parameters:\n    command_timeout: true\n", "command_timeout"),
    ("plant", "plant:\n  ros__parameters:\n    realtime_priority: 120\n", "realtime_priority"),
    ("controller", "controller:\n  ros__parameters:\n    realtime_priority: -1\n", "priority"),
    ("trajectory", "trajectory:\n  ros__parameters:\n    preview_points: many\n", "preview_points"),
    ("plant", "plant:\n  ros__parameters:\n    joint_names: [a, a]\n", "joint_names[1]"),
    ("trajectory", "trajectory:\n  ros__parameters:\n    joint_names: ['', b]\n", "joint_names[0]"),
    ("controller", "controller:\n  ros__parameters:\n    joint_names: [j, j]\n", "joint_names[1]"),
    ("recorder", "recorder:\n  ros__parameters:\n    flush_period: often\n", "flush_period"),
    ("recorder", "recorder:\n  ros__parameters:\n    realtime_priority: 100\n", "priority"),
    *[
        (
            n,
            f"{n}:\n  ros__parameters:\n    time_mode: realtime\n    use_sim_time: true\n",
            "use_sim_time",
        )
        for n in ("plant", "controller", "trajectory")
    ],
    ("controller", "controller:\n  ros__parameters:\n    tf: [unclosed\n", "params"),
    ("controller", "- a\n- list\n", "params"),
]


@pytest.mark.parametrize(
    ("node", "text", "word"),
    NODE_CASES,
    ids=[f"{n}-{w}-{i}" for i, (n, _, w) in enumerate(NODE_CASES)],
)
def test_node_refuses_bad_params_file_with_one_line(
    ros_env: dict[str, str], tmp_path: Path, node: str, text: str, word: str
) -> None:
    params = tmp_path / "bad.yaml"
    params.write_text(text)
    extra = ["-p", f"output:={tmp_path / 'bag'}"] if node == "recorder" else []
    res = run_node(node, ["--ros-args", "--params-file", str(params), *extra], ros_env, 60.0)
    line = one_line_failure(res)
    assert word in line, line
    assert not (tmp_path / "bag").exists()


def test_node_refuses_a_missing_params_file(ros_env: dict[str, str], tmp_path: Path) -> None:
    missing = tmp_path / "nope.yaml"
    res = run_node("controller", ["--ros-args", "--params-file", str(missing)], ros_env, 60.0)
    line = one_line_failure(res)
    assert "nope.yaml" in line, line


# (file text, word the error line must contain)
RUN_CASES = [
    ("controller:\n  ros__parameters:\n    tf: two\n", "tf"),
    ("plant:\n  ros__parameters:\n    duration_typo: 1.0\n    initial_dq: fast\n", "initial_dq"),
    ("controller:\n  ros__parameters:\n    tf: [unclosed\n", "params"),
    ("- a\n- list\n", "params"),
    ("controller: 5\n", "controller"),
    ("", "params"),
]


@pytest.mark.parametrize(("text", "word"), RUN_CASES, ids=[str(i) for i in range(len(RUN_CASES))])
def test_run_refuses_bad_params_with_one_line(
    ros_env: dict[str, str], tmp_path: Path, text: str, word: str
) -> None:
    params = tmp_path / "bad.yaml"
    params.write_text(text)
    out = tmp_path / "out"
    res = tvsmc(
        ["run", "--params", str(params), "--duration", "0.2", "--out", str(out), "--quiet"],
        ros_env,
        timeout=120,
    )
    line = one_line_failure(res)
    assert line.startswith("tvsmc run: "), line
    assert word in line, line
    assert not (out / "bag").exists(), "a bag was started for a refused configuration"


def test_run_refuses_a_missing_params_file(ros_env: dict[str, str], tmp_path: Path) -> None:
    res = tvsmc(
        ["run", "--params", str(tmp_path / "nope.yaml"), "--out", str(tmp_path / "o")],
        ros_env,
        timeout=60,
    )
    line = one_line_failure(res)
    assert res.returncode == 2 and "nope.yaml" in line, line


def test_run_never_writes_into_an_existing_output(ros_env: dict[str, str], tmp_path: Path) -> None:
    out = tmp_path / "existing"
    expected = sentinel_dir(out)
    res = tvsmc(["run", "--duration", "0.2", "--out", str(out)], ros_env, timeout=60)
    line = one_line_failure(res)
    assert res.returncode == 2 and "exists" in line, line
    assert snapshot(out) == expected
