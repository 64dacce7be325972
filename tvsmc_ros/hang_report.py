"""Native stacks of a node process that does not stop, for its log (RELIABILITY.md D22).

A node's own stop deadline (:mod:`tvsmc_ros.nodes.process`) dumps its *Python* frames; a hang
inside the middleware's teardown is below them (rcl, rmw, the DDS threads). Whoever stops the
node (:meth:`tvsmc_ros.graph.Graph.stop`, the tests) calls :func:`native_stacks` when it has
not exited :data:`HANG_REPORT_S` after the stop signal, before the node's deadline ends it.

Tools, each used when installed: ``py-spy dump --native`` (the ``test`` extra installs it:
every Python thread with its native frames) and ``gdb -batch`` ("thread apply all bt": every
thread, the middleware's included). Both attach with ptrace and stop the process for the time
of the dump (a second or a few); neither changes what it does afterwards.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import time
from collections.abc import Callable
from typing import Any

__all__ = ["AFTER_REPORT_S", "HANG_REPORT_S", "native_stacks", "wait_reporting_hang"]

HANG_REPORT_S = 6.0
"""Wait after a stop signal before a still-running node's stacks are taken [s] (below the
nodes' 8 s stop deadline, so the process is still there to be looked at)."""

AFTER_REPORT_S = 3.0
"""Least wait after the report before SIGKILL [s], so the node's own stop deadline can add
its Python stacks to its log."""


def _tool(name: str) -> str | None:
    """``name`` beside this interpreter (a venv's bin) or on PATH."""
    path = os.pathsep.join([os.path.dirname(sys.executable), os.environ.get("PATH", "")])
    return shutil.which(name, path=path)


def _run(argv: list[str], timeout: float) -> str:
    try:
        done = subprocess.run(
            argv, capture_output=True, text=True, timeout=timeout, stdin=subprocess.DEVNULL
        )
    except subprocess.TimeoutExpired:
        return f"({argv[0]} did not finish within {timeout:g} s)\n"
    except OSError as exc:
        return f"({argv[0]} could not run: {exc})\n"
    return done.stdout + done.stderr


def native_stacks(pid: int, timeout: float = 20.0) -> str:
    """Every thread's native stack of process ``pid``, as text, from the tools installed.

    Parameters
    ----------
    pid : int
        The process to look at (this user's, or any when root: ptrace).
    timeout : float
        Longest time given to each tool [s].

    Returns
    -------
    str
        A report headed ``native stacks of pid <pid>``; it says so when no tool is installed
        or a tool failed (it never raises for that).
    """
    parts = [f"--- native stacks of pid {pid} (tvsmc_ros.hang_report) ---\n"]
    py_spy = _tool("py-spy")
    if py_spy is not None:
        parts.append(_run([py_spy, "dump", "--native", "--pid", str(pid)], timeout))
    gdb = _tool("gdb")
    if gdb is not None:
        parts.append(
            _run([gdb, "-p", str(pid), "-batch", "-nx", "-ex", "thread apply all bt"], timeout)
        )
    if py_spy is None and gdb is None:
        parts.append("(neither py-spy nor gdb is installed: no native stacks)\n")
    parts.append("--- end of native stacks ---\n")
    return "".join(parts)


def wait_reporting_hang(
    proc: subprocess.Popen[Any],
    start: float,
    grace: float,
    report: Callable[[str], None],
) -> int | None:
    """Wait for ``proc``, signalled at ``start`` (time.monotonic() [s]), to exit.

    Still running :data:`HANG_REPORT_S` (or ``grace / 2``) after ``start``: its
    :func:`native_stacks` go to ``report``; then it gets until ``start + grace``, and at least
    :data:`AFTER_REPORT_S` more, before SIGKILL.

    Returns its exit code, or None when it had to be killed (and has been reaped).
    """
    report_at = start + min(HANG_REPORT_S, grace / 2)
    try:
        return proc.wait(timeout=max(0.1, report_at - time.monotonic()))
    except subprocess.TimeoutExpired:
        report(native_stacks(proc.pid))
    try:
        return proc.wait(timeout=max(AFTER_REPORT_S, start + grace - time.monotonic()))
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
        return None
