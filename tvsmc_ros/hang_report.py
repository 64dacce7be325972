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

__all__ = ["HANG_REPORT_S", "native_stacks"]

HANG_REPORT_S = 6.0
"""Wait after a stop signal before a still-running node's stacks are taken [s] (below the
nodes' 8 s stop deadline, so the process is still there to be looked at)."""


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
