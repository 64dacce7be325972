"""Shutdown of ``tvsmc run`` beyond test/tools/test_run.py (which covers one SIGINT to the
parent): SIGTERM, Ctrl-C delivered to the whole process group as a terminal does, a second
Ctrl-C during the shutdown, and SIGKILL of the parent (no orphan may survive it: the children
must die with their parent, PR_SET_PDEATHSIG)."""

from __future__ import annotations

import os
import signal
import subprocess
import time
from pathlib import Path

import pytest
from rosbags.highlevel import AnyReader

from .probes import CLI, REPO, kill_pids, pids_with, wait_for, wait_gone


def _start(out: Path, env: dict[str, str], *, group: bool) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [
            *CLI,
            "run",
            "--duration",
            "600",
            "--out",
            str(out),
            "--no-plots",
            "--quiet",
            # a recorder on sim time never discovers the topics (its timers wait for a /clock
            # that the lockstep plant only sends after start): see docs/RELIABILITY.md, D7
            "--set",
            "recorder.use_sim_time=false",
        ],
        env=env,
        cwd=REPO,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=group,
    )


def _wait_running(out: Path, proc: subprocess.Popen[str]) -> None:
    def running() -> bool:
        log = out / "logs" / "plant.log"
        return (
            bool(list((out / "bag").glob("*.mcap")))
            and log.exists()
            and "step 0" in log.read_text(errors="replace")
        )

    ok = wait_for(lambda: running() or proc.poll() is not None, 90.0, 0.2)
    if not ok or proc.poll() is not None:
        if proc.poll() is None:
            proc.kill()
        out_text, err_text = proc.communicate(timeout=30)
        raise AssertionError(f"the run did not start:\n{out_text[-1500:]}\n{err_text[-3000:]}")
    time.sleep(1.0)


def _children(out: Path) -> list[int]:
    return [
        p
        for p in pids_with(str(out))
        if "tvsmc_ros.nodes." in Path(f"/proc/{p}/cmdline").read_bytes().decode(errors="replace")
    ]


@pytest.mark.parametrize("how", ["sigterm", "group_sigint_twice"])
def test_run_stops_cleanly_on_signals(ros_env: dict[str, str], tmp_path: Path, how: str) -> None:
    out = tmp_path / "run"
    proc = _start(out, ros_env, group=how != "sigterm")
    try:
        _wait_running(out, proc)
        assert len(_children(out)) == 4, "expected four node processes"
        if how == "sigterm":
            proc.send_signal(signal.SIGTERM)
        else:
            os.killpg(proc.pid, signal.SIGINT)  # what Ctrl-C in a terminal does
            time.sleep(0.3)
            os.killpg(proc.pid, signal.SIGINT)  # impatient user: must not break the bag
        stdout, stderr = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        left = wait_gone(str(out), 5.0)
        kill_pids(left)
    assert proc.returncode == 0, stdout + stderr
    assert "Traceback" not in stderr, stderr
    assert "interrupted" in stdout
    assert left == [], f"orphans left: {left}"
    with AnyReader([out / "bag"]) as reader:  # complete: summary and metadata.yaml
        counts = {c.topic: c.msgcount for c in reader.connections}
    assert counts["/joint_states"] > 100, counts
    assert (out / "bag" / "metadata.yaml").is_file()
    for name in ("plant", "controller", "trajectory", "recorder"):
        log = (out / "logs" / f"{name}.log").read_text(errors="replace")
        assert "Traceback" not in log, f"{name}:\n{log[-2000:]}"


def test_sigkill_of_the_parent_leaves_no_orphans(ros_env: dict[str, str], tmp_path: Path) -> None:
    out = tmp_path / "killed"
    proc = _start(out, ros_env, group=False)
    children: list[int] = []
    try:
        _wait_running(out, proc)
        children = _children(out)
        assert len(children) == 4
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=10)
        left = wait_gone(str(out), 10.0)
    finally:
        if proc.poll() is None:
            proc.kill()
        kill_pids(pids_with(str(out)))  # clean up after a failure: these are our children
    assert left == [], f"children survived their parent's SIGKILL: {left}"
