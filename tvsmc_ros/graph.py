"""Start and stop the three node processes of the graph (ROS-free: importable without rclpy).

>>> with Graph(params_file, env=env).start() as graph:   # doctest: +SKIP
...     graph.wait("plant", timeout=30.0)

Each node runs as ``<python> -m tvsmc_ros.nodes.<name> --ros-args --params-file <file>
[extra args]`` with its stdout/stderr in ``<log_dir>/<name>.log``. :meth:`Graph.stop` sends
SIGINT (the nodes exit 0 on it), then SIGKILL after a grace period. :func:`write_params` derives
a parameters file from ``config/params.yaml`` with per-node overrides.
"""

from __future__ import annotations

import copy
import functools
import os
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from types import TracebackType
from typing import IO, Any

import yaml

from tvsmc_ros.hang_report import wait_reporting_hang

NODES = ("plant", "trajectory", "controller")
DEFAULT_PARAMS = Path(__file__).resolve().parents[1] / "config" / "params.yaml"


def load_params(path: str | os.PathLike[str] = DEFAULT_PARAMS) -> dict[str, Any]:
    """A parameters file as ``{node: {"ros__parameters": {...}}}``."""
    with open(path, encoding="utf-8") as fh:
        data = yaml.safe_load(fh)
    if not isinstance(data, dict):
        raise ValueError(f"{path}: not a ROS parameters file")
    return data


def _merge(base: dict[str, Any], changes: Mapping[str, Any]) -> None:
    for key, value in changes.items():
        if isinstance(value, Mapping) and isinstance(base.get(key), dict):
            _merge(base[key], value)
        else:
            base[key] = value


def write_params(
    path: str | os.PathLike[str],
    overrides: Mapping[str, Mapping[str, Any]] | None = None,
    base: str | os.PathLike[str] = DEFAULT_PARAMS,
) -> Path:
    """Write ``base`` with ``overrides`` ({node: {param: value}}, nested dicts merged) to path."""
    data = copy.deepcopy(load_params(base))
    for node, params in (overrides or {}).items():
        node_section = data.setdefault(node, {})
        if not isinstance(node_section, dict) or not isinstance(
            node_section.setdefault("ros__parameters", {}), dict
        ):
            raise ValueError(f"{base}: section {node!r} must be a mapping with ros__parameters")
        section = node_section["ros__parameters"]
        _merge(section, params)
    out = Path(path)
    out.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    return out


def realtime_overrides(**extra: Mapping[str, Any]) -> dict[str, dict[str, Any]]:
    """Overrides that switch every node to realtime (system clock), plus ``extra`` per node."""
    out: dict[str, dict[str, Any]] = {
        n: {"time_mode": "realtime", "use_sim_time": False} for n in NODES
    }
    for node, params in extra.items():
        out.setdefault(node, {}).update(params)
    return out


def node_command(
    name: str,
    params_file: str | os.PathLike[str],
    extra: Sequence[str] = (),
    python: str = sys.executable,
) -> list[str]:
    """argv of one node process."""
    return [
        python,
        "-m",
        f"tvsmc_ros.nodes.{name}",
        "--ros-args",
        "--params-file",
        str(params_file),
        *extra,
    ]


def _die_with_parent() -> None:
    """In the child before exec: SIGTERM when the parent process dies (Linux prctl)."""
    import ctypes

    try:
        libc = ctypes.CDLL("libc.so.6", use_errno=True)
        libc.prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG = 1
    except OSError:
        pass


class Graph:
    """The node processes of one run.

    Parameters
    ----------
    params_file : path
        ROS parameters file given to every node.
    env : mapping, optional
        Environment of the children (must carry ROS_DOMAIN_ID, ROS_AUTOMATIC_DISCOVERY_RANGE and
        a PYTHONPATH that finds tvsmc_ros); default: this process's environment.
    nodes : sequence of str
        Which nodes to start (default plant, trajectory, controller), in this order.
    extra_args : mapping, optional
        node -> extra ``--ros-args`` arguments (e.g. ``["-p", "duration:=3.0"]``).
    log_dir : path, optional
        Where ``<node>.log`` files go (default: a new temporary directory).
    isolate : bool
        Start every node in its own session (a terminal's Ctrl-C reaches only this process,
        which then stops the nodes in order with :meth:`stop`).
    """

    def __init__(
        self,
        params_file: str | os.PathLike[str],
        *,
        env: Mapping[str, str] | None = None,
        nodes: Sequence[str] = NODES,
        extra_args: Mapping[str, Sequence[str]] | None = None,
        log_dir: str | os.PathLike[str] | None = None,
        python: str = sys.executable,
        isolate: bool = False,
    ) -> None:
        self.params_file = Path(params_file)
        self.isolate = isolate
        self.env = dict(env if env is not None else os.environ)
        self.nodes = tuple(nodes)
        self.extra_args = {k: list(v) for k, v in (extra_args or {}).items()}
        self.log_dir = Path(log_dir) if log_dir else Path(tempfile.mkdtemp(prefix="tvsmc_graph_"))
        self.python = python
        self.procs: dict[str, subprocess.Popen[bytes]] = {}
        self._logs: dict[str, IO[bytes]] = {}

    def start(self) -> Graph:
        """Start every node process (returns self)."""
        self.log_dir.mkdir(parents=True, exist_ok=True)
        for name in self.nodes:
            log = open(self.log_dir / f"{name}.log", "wb")  # noqa: SIM115 - closed in stop()
            self._logs[name] = log
            self.procs[name] = subprocess.Popen(
                node_command(name, self.params_file, self.extra_args.get(name, ()), self.python),
                env=self.env,
                stdout=log,
                stderr=subprocess.STDOUT,
                start_new_session=self.isolate,
                preexec_fn=_die_with_parent if self.isolate else None,
            )
        return self

    def log(self, name: str) -> str:
        """The output of node ``name`` so far."""
        path = self.log_dir / f"{name}.log"
        return path.read_text(encoding="utf-8", errors="replace") if path.exists() else ""

    def wait(self, name: str, timeout: float) -> int:
        """Wait for node ``name`` to exit [s]; its return code (TimeoutExpired on timeout)."""
        return self.procs[name].wait(timeout=timeout)

    def alive(self) -> dict[str, bool]:
        """node -> still running."""
        return {name: p.poll() is None for name, p in self.procs.items()}

    def stop(self, grace: float = 10.0) -> dict[str, int]:
        """SIGINT every running node, SIGKILL after ``grace`` s; node -> return code.

        A node still running :data:`~tvsmc_ros.hang_report.HANG_REPORT_S` after the signal gets
        its native stacks appended to its log (:func:`~tvsmc_ros.hang_report.native_stacks`),
        and then at least 3 s more, so that its own stop deadline can add its Python stacks
        (:func:`~tvsmc_ros.hang_report.wait_reporting_hang`).
        """
        for p in self.procs.values():
            if p.poll() is None:
                p.send_signal(signal.SIGINT)
        t0 = time.monotonic()
        codes: dict[str, int] = {}
        for name, p in self.procs.items():
            code = wait_reporting_hang(p, t0, grace, functools.partial(self._append_log, name))
            codes[name] = -signal.SIGKILL if code is None else code
        for log in self._logs.values():
            log.close()
        self._logs.clear()
        return codes

    def _append_log(self, name: str, text: str) -> None:
        """Append ``text`` (a hang report) to ``name``'s log."""
        log = self._logs.get(name)
        if log is None:
            return
        log.write(text.encode("utf-8", errors="replace"))
        log.flush()

    def __enter__(self) -> Graph:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.stop()
