"""hang_report: native stacks of a process that does not stop, and Graph.stop's use of it."""

from __future__ import annotations

import os
import stat
import subprocess
import sys
import textwrap
import time
from pathlib import Path

from tvsmc_ros.graph import Graph
from tvsmc_ros.hang_report import HANG_REPORT_S, _tool, native_stacks

# A process stuck in a lock, as a middleware teardown would be, ignoring SIGINT.
STUCK = textwrap.dedent(
    """
    import signal, sys, threading
    signal.signal(signal.SIGINT, signal.SIG_IGN)

    def stuck_in_teardown_here():
        lock = threading.Lock()
        lock.acquire()
        print("ready", flush=True)
        lock.acquire()

    stuck_in_teardown_here()
    """
)


def test_py_spy_is_installed() -> None:
    """The test extra installs it: without it a hang's report would hold no stacks."""
    assert _tool("py-spy") is not None, "py-spy missing: pip install -e .[test]"


def test_native_stacks_of_a_stuck_process_name_its_frames() -> None:
    proc = subprocess.Popen(
        [sys.executable, "-c", STUCK], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    try:
        assert proc.stdout is not None and proc.stdout.readline().strip() == "ready"
        report = native_stacks(proc.pid)
    finally:
        proc.kill()
        proc.wait()
    assert report.startswith(f"--- native stacks of pid {proc.pid}")
    assert "stuck_in_teardown_here" in report, report  # the Python frame
    assert "PyThread_acquire_lock" in report, report  # the native frame below it
    assert report.rstrip().endswith("--- end of native stacks ---")


def test_native_stacks_of_a_gone_process_say_so_and_do_not_raise() -> None:
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    report = native_stacks(proc.pid, timeout=10.0)
    assert f"pid {proc.pid}" in report and "end of native stacks" in report


def test_graph_stop_appends_a_hung_nodes_stacks_to_its_log(tmp_path: Path) -> None:
    """Graph.stop on a node process that ignores SIGINT: its log gets the native stacks
    after HANG_REPORT_S, then it is killed at the end of the grace period."""
    python = tmp_path / "python"
    # Graph runs ``<python> -m tvsmc_ros.nodes.<name> ...``: this one ignores its arguments
    python.write_text(f"#!/bin/sh\nexec {sys.executable} -c '{STUCK}'\n")
    python.chmod(python.stat().st_mode | stat.S_IXUSR)
    graph = Graph(
        tmp_path / "params.yaml",
        nodes=("trajectory",),
        log_dir=tmp_path / "logs",
        python=str(python),
        env=dict(os.environ),
    ).start()
    deadline = time.monotonic() + 30.0
    while "ready" not in graph.log("trajectory") and time.monotonic() < deadline:
        time.sleep(0.05)
    t0 = time.monotonic()
    codes = graph.stop(grace=8.0)
    waited = time.monotonic() - t0
    log = graph.log("trajectory")
    assert codes == {"trajectory": -9}
    assert waited >= min(HANG_REPORT_S, 4.0)
    assert "native stacks of pid" in log and "stuck_in_teardown_here" in log, log
