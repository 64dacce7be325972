"""Helpers of the reliability tests: CLI runs with timeouts, output snapshots, hostile bags,
process inspection through /proc, and a test-side ROS node that injects messages into and
collects the output of the real node processes (nothing of rclpy is mocked).

The ROS part imports rclpy lazily, so the file-only tests (hostile files, numerics) never
touch DDS.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from tvsmc_ros.hang_report import wait_reporting_hang

REPO = Path(__file__).resolve().parents[2]
CLI = [sys.executable, "-m", "tvsmc_ros.tools.cli"]
H_NS = 1_000_000
S_NS = 1_000_000_000


# --- subprocesses -----------------------------------------------------------------------------


def tvsmc(
    args: Sequence[str], env: dict[str, str], timeout: float = 60.0
) -> subprocess.CompletedProcess[str]:
    """Run ``tvsmc <args>`` to completion; a hang fails the test (TimeoutExpired)."""
    return subprocess.run(
        [*CLI, *args], env=env, capture_output=True, text=True, timeout=timeout, cwd=REPO
    )


def node_run(
    name: str, args: Sequence[str], env: dict[str, str], timeout: float = 60.0
) -> subprocess.CompletedProcess[str]:
    """Run the node executable ``tvsmc_ros.nodes.<name>`` with ``args`` to completion."""
    return subprocess.run(
        [sys.executable, "-m", f"tvsmc_ros.nodes.{name}", *args],
        env=env,
        capture_output=True,
        text=True,
        timeout=timeout,
        cwd=REPO,
    )


def one_line_failure(res: subprocess.CompletedProcess[str]) -> str:
    """Check a clean failure: exit != 0, no traceback, exactly one non-empty stderr line."""
    what = f"exit {res.returncode}\nstdout:\n{res.stdout[-2000:]}\nstderr:\n{res.stderr[-4000:]}"
    assert res.returncode != 0, what
    assert "Traceback" not in res.stderr and "Traceback" not in res.stdout, what
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, what
    return lines[0]


def snapshot(root: Path) -> dict[str, bytes]:
    """relative path -> bytes of every file under ``root`` (directories as b'<dir>')."""
    if not root.exists():
        return {}
    if root.is_file():
        return {".": root.read_bytes()}
    out: dict[str, bytes] = {}
    for p in sorted(root.rglob("*")):
        out[str(p.relative_to(root))] = b"<dir>" if p.is_dir() else p.read_bytes()
    return out


def sentinel_dir(path: Path) -> dict[str, bytes]:
    """Create ``path`` holding a sentinel file; returns its snapshot."""
    path.mkdir(parents=True, exist_ok=True)
    (path / "SENTINEL.txt").write_text("do not touch\n")
    return snapshot(path)


# --- /proc --------------------------------------------------------------------------------------


def cmdline(pid: int) -> str:
    try:
        raw = Path(f"/proc/{pid}/cmdline").read_bytes()
        return raw.replace(b"\0", b" ").decode(errors="replace")
    except OSError:
        return ""


def alive(pid: int) -> bool:
    """Running (not a zombie)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"


def pids_with(marker: str) -> list[int]:
    """Live processes whose command line contains ``marker`` (this process excluded)."""
    found = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit() and int(entry.name) != os.getpid():
            pid = int(entry.name)
            if marker in cmdline(pid) and alive(pid):
                found.append(pid)
    return found


def kill_pids(pids: Iterable[int]) -> None:
    """SIGKILL the given pids (processes this test started, directly or through tvsmc run)."""
    for pid in pids:
        with contextlib.suppress(ProcessLookupError):
            os.kill(pid, signal.SIGKILL)


def wait_gone(marker: str, timeout: float) -> list[int]:
    """Wait until no process carries ``marker``; returns the survivors."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        left = pids_with(marker)
        if not left:
            return []
        time.sleep(0.1)
    return pids_with(marker)


def rss_kb(pid: int) -> int | None:
    """VmRSS [kB] of ``pid`` or None when it is gone."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    except OSError:
        return None
    return None


def wait_for(cond: Callable[[], bool], timeout: float, step: float = 0.05) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if cond():
            return True
        time.sleep(step)
    return cond()


# --- bags ---------------------------------------------------------------------------------------


def project_bag(path: Path, steps: int = 400, chunk_size: int = 8 * 1024) -> Path:
    """A bag of the synthetic experiment written by the project's own BagWriter."""
    from bag_factory import TS, experiment_messages, make_experiment

    from tvsmc_ros.bag.writer import BagWriter

    msgs = experiment_messages(make_experiment(steps=steps), with_clock=True)
    with BagWriter(path, chunk_size=chunk_size) as w:
        for topic, typ, log, msg in msgs:
            w.add_topic(topic, typ)
            w.write(topic, bytes(TS.serialize_cdr(msg, typ)), log)
    return path


def rosbags_bag(path: Path, steps: int = 400) -> Path:
    """The same experiment written by rosbags' rosbag2 writer (MCAP, zstd)."""
    from bag_factory import experiment_messages, make_experiment, write_rosbags_bag

    return write_rosbags_bag(path, experiment_messages(make_experiment(steps=steps)))


def wrong_schema_bag(path: Path, *, lie: bool) -> Path:
    """/joint_states as std_msgs/String (``lie``: declared JointState, bytes of a String)."""
    from bag_factory import TS, experiment_messages, make_experiment

    from tvsmc_ros.bag.writer import BagWriter

    string = TS.types["std_msgs/msg/String"]
    msgs = experiment_messages(make_experiment(steps=200))
    with BagWriter(path) as w:
        for topic, typ, log, msg in msgs:
            if topic == "/joint_states":
                w.add_topic(topic, typ if lie else "std_msgs/msg/String")
                data = TS.serialize_cdr(string(data=f"q={log}"), "std_msgs/msg/String")
            else:
                w.add_topic(topic, typ)
                data = TS.serialize_cdr(msg, typ)
            w.write(topic, bytes(data), log)
    return path


def mcap_of(bag: Path) -> Path:
    return next(bag.glob("*.mcap"))


def copy_bag(src: Path, dst: Path, mutate: Callable[[bytes], bytes] | None = None) -> Path:
    """Copy a bag directory, passing its MCAP bytes through ``mutate``."""
    shutil.copytree(src, dst)
    if mutate is not None:
        f = mcap_of(dst)
        f.write_bytes(mutate(f.read_bytes()))
    return dst


def flip(offset_fraction: float, bit: int = 0x10) -> Callable[[bytes], bytes]:
    def mutate(data: bytes) -> bytes:
        b = bytearray(data)
        b[int(len(b) * offset_fraction)] ^= bit
        return bytes(b)

    return mutate


def cut(keep: float | int) -> Callable[[bytes], bytes]:
    """Keep a fraction (float) or drop ``-keep`` bytes from the end (negative int)."""

    def mutate(data: bytes) -> bytes:
        n = int(len(data) * keep) if isinstance(keep, float) else len(data) + keep
        return data[:n]

    return mutate


def hostile_bags(root: Path) -> dict[str, Path]:
    """name -> a hostile bag input (directory, file, or a path that does not exist)."""
    good = project_bag(root / "good")
    rb = rosbags_bag(root / "rosbags_good")
    out: dict[str, Path] = {}
    for frac in (0.05, 0.3, 0.6, 0.95):
        out[f"truncated_{int(frac * 100)}pct"] = copy_bag(good, root / f"cut{frac}", cut(frac))
    out["truncated_last_byte"] = copy_bag(good, root / "cut_1", cut(-1))
    out["truncated_rosbags_50pct"] = copy_bag(rb, root / "rbcut", cut(0.5))
    for frac in (0.02, 0.4, 0.8, 0.97):
        out[f"bitflip_{int(frac * 100)}pct"] = copy_bag(good, root / f"flip{frac}", flip(frac))
    out["bitflip_rosbags_40pct"] = copy_bag(rb, root / "rbflip", flip(0.4))
    empty = root / "empty"
    empty.mkdir()
    (empty / "empty_0.mcap").write_bytes(b"")
    out["empty_mcap"] = empty
    out["empty_file"] = root / "empty_file.mcap"
    out["empty_file"].write_bytes(b"")
    text = root / "text"
    text.mkdir()
    (text / "text_0.mcap").write_text("this is not a bag\n" * 20)
    out["not_mcap"] = text
    out["sqlite3_like"] = root / "bag.db3"
    out["sqlite3_like"].write_bytes(b"SQLite format 3\x00" + b"\x00" * 200)
    out["wrong_schema_string"] = wrong_schema_bag(root / "wrong_type", lie=False)
    out["wrong_schema_lying"] = wrong_schema_bag(root / "lying", lie=True)
    out["missing_path"] = root / "does_not_exist"
    broken_meta = copy_bag(good, root / "broken_meta")
    (broken_meta / "metadata.yaml").write_text("rosbag2_bagfile_information: [unclosed\n  : :\n")
    out["broken_metadata_yaml"] = broken_meta
    wrong_meta = copy_bag(good, root / "wrong_meta")
    (wrong_meta / "metadata.yaml").write_text("- just\n- a list\n")
    out["metadata_not_a_mapping"] = wrong_meta
    no_mcap = root / "no_mcap"
    no_mcap.mkdir()
    (no_mcap / "metadata.yaml").write_text((good / "metadata.yaml").read_text())
    out["dir_without_mcap"] = no_mcap
    return out


# --- ROS ----------------------------------------------------------------------------------------


@dataclass
class Seen:
    """What the injector received: commands, diagnostics and joint states, in arrival order."""

    commands: list[tuple[int | None, np.ndarray]] = field(default_factory=list)
    diags: list[tuple[int, dict[str, np.ndarray]]] = field(default_factory=list)
    states: list[tuple[int, np.ndarray, np.ndarray, np.ndarray]] = field(default_factory=list)
    loop: list[Any] = field(default_factory=list)  # the plant's /diagnostics statuses
    references: list[float] = field(default_factory=list)  # /reference arrivals [monotonic s]

    def command_at(self, t_ns: int) -> np.ndarray | None:
        for t, tau in self.commands:
            if t == t_ns:
                return tau
        return None

    def diag_at(self, t_ns: int) -> dict[str, np.ndarray] | None:
        for t, rows in self.diags:
            if t == t_ns:
                return rows
        return None


class Injector:
    """A test-side node: publishes states/references/commands, collects the graph's output.

    Every received command is kept as (stamp or None, data) WITHOUT validation, so a NaN or
    over-limit command would be seen.
    """

    def __init__(self, name: str, *, states: bool = True, diags: bool = True) -> None:
        import rclpy
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Float64MultiArray
        from trajectory_msgs.msg import JointTrajectory

        from tvsmc_ros.nodes.common import REFERENCE_QOS, STREAM_QOS, make_executor

        self.node = rclpy.create_node(name)
        self.seen = Seen()
        self.executor = make_executor()
        self.executor.add_node(self.node)
        self.js_pub = self.node.create_publisher(JointState, "/joint_states", STREAM_QOS)
        self.ref_pub = self.node.create_publisher(JointTrajectory, "/reference", REFERENCE_QOS)
        self.cmd_pub = self.node.create_publisher(
            Float64MultiArray, "/effort_controller/commands", STREAM_QOS
        )
        self.node.create_subscription(
            Float64MultiArray, "/effort_controller/commands", self._on_cmd, STREAM_QOS
        )
        if diags:
            self.node.create_subscription(
                Float64MultiArray, "/tvsmc/diagnostics", self._on_diag, STREAM_QOS
            )
        if states:
            self.node.create_subscription(JointState, "/joint_states", self._on_state, STREAM_QOS)
        from diagnostic_msgs.msg import DiagnosticArray

        self.node.create_subscription(
            DiagnosticArray, "/diagnostics", self._on_loop_health, 10, raw=True
        )
        self.node.create_subscription(
            JointTrajectory,
            "/reference",
            lambda _data: self.seen.references.append(time.monotonic()),
            REFERENCE_QOS,
            raw=True,
        )

    def _on_loop_health(self, data: bytes) -> None:
        from tvsmc_ros.nodes.loop_diagnostics import decode_diagnostic_array

        self.seen.loop.extend(decode_diagnostic_array(data)[1])

    def _on_cmd(self, msg: Any) -> None:
        from tvsmc_ros.nodes.messages import command_stamp

        self.seen.commands.append((command_stamp(msg), np.array(msg.data, dtype=float)))

    def _on_diag(self, msg: Any) -> None:
        from tvsmc_ros.nodes.messages import read_diagnostics

        self.seen.diags.append(read_diagnostics(msg))

    def _on_state(self, msg: Any) -> None:
        from tvsmc_ros.nodes.common import time_to_ns

        self.seen.states.append(
            (
                time_to_ns(msg.header.stamp),
                np.array(msg.position, dtype=float),
                np.array(msg.velocity, dtype=float),
                np.array(msg.effort, dtype=float),
            )
        )

    def controller_discovered(self) -> bool:
        """The controller's publishers are discovered: commands (besides this injector's own
        publisher) and diagnostics."""
        return (
            self.node.count_publishers("/effort_controller/commands") >= 2
            and self.node.count_publishers("/tvsmc/diagnostics") >= 1
        )

    def controller_ready(self, log: Path) -> bool:
        """A controller alone is ready for this injector's states: it logged ``ready``, its
        state subscription matched this publisher and its publishers are discovered."""
        return (
            self.js_pub.get_subscription_count() > 0
            and "ready" in log.read_text(errors="replace")
            and self.controller_discovered()
        )

    def spin_until(self, cond: Callable[[], bool], timeout: float) -> bool:
        end = time.monotonic() + timeout
        while not cond() and time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.005)
        return cond()

    def spin_for(self, seconds: float) -> None:
        self.spin_until(lambda: False, seconds)

    def reference_report(self, since: float) -> str:
        """What this probe saw of /reference since monotonic ``since``: its writers and windows
        (tells a trajectory node that stopped publishing from a reader that did not match)."""
        got = [t for t in self.seen.references if t >= since]
        last = f", the last {time.monotonic() - got[-1]:.1f} s ago" if got else ""
        return (
            f"probe: {self.node.count_publishers('/reference')} /reference publishers on the "
            f"graph (its own included), {len(got)} windows received since{last}"
        )

    def close(self) -> None:
        self.executor.remove_node(self.node)
        self.node.destroy_node()


def joint_state_msg(
    t_ns: int,
    names: Sequence[str],
    q: Sequence[float],
    dq: Sequence[float],
    effort: Sequence[float] = (),
) -> Any:
    """A JointState with arbitrary (possibly malformed) content."""
    from sensor_msgs.msg import JointState

    from tvsmc_ros.nodes.common import ns_to_time

    msg = JointState()
    msg.header.stamp = ns_to_time(t_ns)
    msg.name = list(names)
    msg.position = [float(v) for v in q]
    msg.velocity = [float(v) for v in dq]
    msg.effort = [float(v) for v in effort]
    return msg


def reference_msg(
    t0_ns: int,
    names: Sequence[str],
    q: np.ndarray,
    dq: np.ndarray,
    ddq: np.ndarray,
    offsets_ns: Sequence[int] | None = None,
) -> Any:
    """A JointTrajectory window with arbitrary (possibly malformed) content; rows = points."""
    from builtin_interfaces.msg import Duration
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    from tvsmc_ros.nodes.common import ns_to_time

    msg = JointTrajectory()
    msg.header.stamp = ns_to_time(t0_ns)
    msg.joint_names = list(names)
    offs = list(offsets_ns) if offsets_ns is not None else [i * H_NS for i in range(len(q))]
    pts = []
    for i in range(len(q)):
        pt = JointTrajectoryPoint()
        pt.positions = [float(v) for v in q[i]]
        pt.velocities = [float(v) for v in dq[i]]
        pt.accelerations = [float(v) for v in ddq[i]]
        pt.time_from_start = Duration(sec=offs[i] // S_NS, nanosec=offs[i] % S_NS)
        pts.append(pt)
    msg.points = pts
    return msg


def command_msg(t_ns: int | None, data: Sequence[float]) -> Any:
    """A Float64MultiArray command (``t_ns`` None: no stamp label)."""
    from std_msgs.msg import Float64MultiArray, MultiArrayDimension

    from tvsmc_ros.core.timebase import format_stamp_label

    msg = Float64MultiArray()
    dims = [MultiArrayDimension(label="joint", size=len(data), stride=len(data))]
    if t_ns is not None:
        dims.append(MultiArrayDimension(label=format_stamp_label(t_ns), size=1, stride=1))
    msg.layout.dim = dims
    msg.data = [float(v) for v in data]
    return msg


def paper_window(t0_ns: int, points: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """q_d, q̇_d, q̈_d of the paper reference at t0 + i h, i < points."""
    from tvsmc_ros.core.trajectories import make_reference

    ref = make_reference("paper")
    rows = [ref.sample((t0_ns + i * H_NS) / 1e9) for i in range(points)]
    return tuple(np.array([r[j] for r in rows]) for j in range(3))  # type: ignore[return-value]


def start_node(
    name: str,
    params_file: Path,
    env: dict[str, str],
    log_dir: Path,
    extra: Sequence[str] = (),
    tag: str = "",
) -> subprocess.Popen[bytes]:
    """One node process, output appended to ``<log_dir>/<name><tag>.log``."""
    from tvsmc_ros.graph import node_command

    log_dir.mkdir(parents=True, exist_ok=True)
    log = open(log_dir / f"{name}{tag}.log", "ab")  # noqa: SIM115 - owned by the child
    try:
        return subprocess.Popen(
            node_command(name, params_file, extra), env=env, stdout=log, stderr=subprocess.STDOUT
        )
    finally:
        log.close()


def stop_proc(proc: subprocess.Popen[Any], sig: int = signal.SIGINT, timeout: float = 15.0) -> int:
    """Signal a process and wait; SIGKILL after ``timeout`` (-9999). Returns the exit code.

    Still running half-way (at most 6 s): its native stacks go to the test's output (D22),
    then it gets more time for its own stop deadline (Python stacks in its log).
    """
    if proc.poll() is None:
        proc.send_signal(sig)
    code = wait_reporting_hang(
        proc, time.monotonic(), timeout, lambda text: print(text, flush=True)
    )
    return -9999 if code is None else code


# --- a graph of node processes with a probe (the fault tests) ---------------------------------


@dataclass
class Run:
    """A graph of node processes and the probe watching it (the fault and clock-step tests)."""

    params: Path
    env: dict[str, str]
    logs: Path
    procs: dict[str, Any]
    inj: Injector

    def log(self, name: str) -> str:
        return "".join(p.read_text(errors="replace") for p in sorted(self.logs.glob(f"{name}*")))

    def all_logs(self) -> str:
        return "\n".join(f"--- {n}\n{self.log(n)[-2500:]}" for n in self.procs)

    def restart(self, name: str, tag: str) -> None:
        self.procs[name] = start_node(name, self.params, self.env, self.logs, tag=tag)

    def longest_state_gap(self, t0: int) -> int:
        """The longest step between the probe's state stamps from ``t0`` on [ns] (its
        subscription is reliable: a gap is time in which the plant published nothing)."""
        stamps = sorted(t for t, *_ in self.inj.seen.states if t > t0)
        return int(np.diff(np.array([t0, *stamps])).max()) if stamps else 0

    def latest_state(self) -> int:
        """The newest stamp seen anywhere (states, commands, diagnostics) after draining."""
        self.inj.spin_for(0.1)
        seen = self.inj.seen
        stamps = [seen.states[-1][0] if seen.states else -1]
        stamps += [t for t, _ in seen.commands[-5:] if t is not None]
        stamps += [t for t, _ in seen.diags[-5:]]
        return max(stamps)

    def diags_after(self, t_ns: int) -> list[tuple[int, dict[str, np.ndarray]]]:
        return [(t, r) for t, r in self.inj.seen.diags if t > t_ns]


SHORT_LEASE_PROFILE = """<?xml version="1.0" encoding="UTF-8"?>
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <participant profile_name="short_lease" is_default_profile="true">
    <rtps><builtin><discovery_config>
      <leaseDuration><sec>5</sec></leaseDuration>
      <leaseAnnouncement><sec>1</sec></leaseAnnouncement>
    </discovery_config></builtin></rtps>
  </participant>
</profiles>
"""
"""Fast DDS participants that peers drop 5 s after their last announcement (default 20 s)."""


def short_lease_env(env: dict[str, str], tmp: Path) -> dict[str, str]:
    """``env`` with the nodes' Fast DDS participants on :data:`SHORT_LEASE_PROFILE`.

    For graphs whose tests SIGKILL nodes: a killed process's reliable readers keep costing
    the writers that served them until its participant's lease runs out, and in that window
    long-lived writers were seen to serve no new reader (RELIABILITY.md D24, D25; session 13:
    a recorder started seconds after a SIGKILLed one got no /reference in 60 s). With a 5 s
    lease the window is 5 s, well inside the tests' 60 s waits.
    """
    path = tmp / "fastdds_short_lease.xml"
    path.write_text(SHORT_LEASE_PROFILE, encoding="utf-8")
    return {
        **env,
        "FASTRTPS_DEFAULT_PROFILES_FILE": str(path),  # Fast DDS 2.x (Jazzy)
        "FASTDDS_DEFAULT_PROFILES_FILE": str(path),  # its newer name
    }


def start_graph(
    tmp: Path, env: dict[str, str], overrides: dict, nodes: tuple[str, ...], probe: str
) -> Run:
    """Write the params file, make the probe, start ``nodes`` (logs under ``tmp/logs``)."""
    from tvsmc_ros.graph import write_params

    params = write_params(tmp / "params.yaml", overrides)
    inj = Injector(probe)
    procs = {n: start_node(n, params, env, tmp / "logs") for n in nodes}
    return Run(params, env, tmp / "logs", procs, inj)


def stop_graph(run: Run) -> dict[str, int]:
    """Stop every node (SIGINT, then as :func:`stop_proc`) and the probe; the exit codes."""
    codes = {n: stop_proc(p) for n, p in run.procs.items()}
    run.inj.close()
    return codes


def assert_safe_commands(run: Run) -> None:
    """Every command the probe saw was finite, of two joints and within the 50 N m limit."""
    for _, tau in run.inj.seen.commands:
        assert tau.shape == (2,) and np.isfinite(tau).all() and np.max(np.abs(tau)) <= 50.0
