"""Helpers shared by the node executables: stamps, QoS profiles, executor and spin loop.

Stamp labels (``stamp=<sec>.<nanosec>``) are the ROS-free helpers of
:mod:`tvsmc_ros.core.timebase`, re-exported here with the ``builtin_interfaces/Time``
conversions. All times are integer nanoseconds [ns] on the wire and inside the nodes.
"""

from __future__ import annotations

import signal
import sys
from collections.abc import Callable, Sequence

import rclpy
import yaml
from builtin_interfaces.msg import Time
from rclpy._rclpy_pybind11 import RCLError
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from tvsmc_ros.core.config import ConfigError
from tvsmc_ros.core.timebase import format_stamp_label, join_ns, parse_stamp_label, split_ns

__all__ = [
    "CLOCK_QOS",
    "STARTUP_ERRORS",
    "LATEST_QOS",
    "EXECUTORS",
    "REFERENCE_QOS",
    "STREAM_QOS",
    "format_stamp_label",
    "make_executor",
    "ns_to_time",
    "params_file_problem",
    "parse_stamp_label",
    "run_node",
    "spin_loop",
    "startup_failure",
    "time_to_ns",
]

#: /reference: a late joiner gets the current preview window (ARCHITECTURE.md).
REFERENCE_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)

#: /clock: best effort, depth 1, like rclcpp::ClockQoS and rclpy's TimeSource subscription. A
#: reliable /clock costs the lockstep loop about 2x in round trips (bench: a reliable extra
#: message to a third process per step); a lost /clock is harmless (the next one supersedes it,
#: and no computation uses the clock: samples carry their stamps).
CLOCK_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.BEST_EFFORT,
    durability=DurabilityPolicy.VOLATILE,
)

#: /joint_states, commands, diagnostics: reliable, volatile; a deep history so that a slower
#: reader (recorder, test probe) loses nothing while it catches up (about 1 s at 1 kHz).
STREAM_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1000,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)


#: Realtime inputs (controller's /joint_states, plant's commands): only the newest sample
#: matters, so a backlog after a stall is dropped by the middleware instead of being worked off.
LATEST_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)


def time_to_ns(stamp: Time) -> int:
    """Integer nanoseconds [ns] of a ``builtin_interfaces/Time``."""
    return join_ns(int(stamp.sec), int(stamp.nanosec))


def ns_to_time(t_ns: int) -> Time:
    """A ``builtin_interfaces/Time`` holding ``t_ns`` [ns] (non-negative)."""
    sec, nsec = split_ns(t_ns)
    return Time(sec=sec, nanosec=nsec)


def make_executor() -> rclpy.executors.Executor:
    """The executor every node spins: ``EventsExecutor`` (about 3x the round trips/s of the
    ``SingleThreadedExecutor`` here); drive it with :func:`spin_loop`, never bare ``spin()``."""
    from rclpy.experimental import EventsExecutor

    return EventsExecutor()


def spin_loop(
    node: Node,
    executor: rclpy.executors.Executor,
    *,
    poll: Callable[[], None] | None = None,
    done: Callable[[], bool] | None = None,
    timeout: float = 0.01,
) -> None:
    """Spin ``node`` with ``spin_once(timeout)`` [s] until shutdown or ``done()``.

    ``poll`` runs after every ``spin_once`` (wall-clock work such as resends). Returns normally
    on ``KeyboardInterrupt`` and ``ExternalShutdownException`` (SIGINT: exit 0).
    """
    stop: list[int] = []

    def request_stop(signum: int, frame: object) -> None:
        # A flag, not an exception: a KeyboardInterrupt raised inside a JIT-compiled kernel or
        # a publish would surface as a SystemError half-way through a control step.
        stop.append(signum)

    old = {sig: signal.signal(sig, request_stop) for sig in (signal.SIGINT, signal.SIGTERM)}
    executor.add_node(node)
    try:
        while rclpy.ok() and not stop and not (done is not None and done()):
            executor.spin_once(timeout_sec=timeout)
            if poll is not None and not stop:
                poll()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except SystemError as exc:  # an interrupt that still landed inside native code
        if not isinstance(exc.__cause__ or exc.__context__, KeyboardInterrupt):
            raise
    finally:
        executor.remove_node(node)
        for sig, handler in old.items():
            signal.signal(sig, handler)


#: Errors that mean "this node cannot start with these parameters": reported in one line.
STARTUP_ERRORS: tuple[type[BaseException], ...] = (
    ConfigError,
    ParameterException,
    RCLError,
    ValueError,
    TypeError,
)


def startup_failure(name: str, exc: BaseException) -> int:
    """Print one line ``<name>: cannot start: <reason>`` on stderr; the exit code (2)."""
    reason = " ".join(str(exc).split()) or type(exc).__name__
    print(f"{name}: cannot start: {reason}", file=sys.stderr, flush=True)
    return 2


def params_file_problem(argv: Sequence[str]) -> str | None:
    """Why a ``--params-file`` of ``argv`` cannot be loaded (missing, not YAML, not a mapping),
    or None. Checked before ``rclpy.init`` so the failure is one line, not rcl's log + trace."""
    args = list(argv)
    for i, arg in enumerate(args):
        if arg != "--params-file":
            continue
        if i + 1 >= len(args):
            return "--params-file needs a path"
        path = args[i + 1]
        try:
            with open(path, encoding="utf-8") as fh:
                data = yaml.safe_load(fh)
        except OSError as exc:
            return f"params file {path}: {exc.strerror or exc}"
        except yaml.YAMLError as exc:
            return f"params file {path} is not valid YAML: {' '.join(str(exc).split())}"
        if not isinstance(data, dict):
            return f"params file {path} is not a mapping of node names to ros__parameters"
    return None


# --- Recorder engineer's section ------------------------------------------------------------
# NOTE (controller/plant engineer): the first version of this section was overwritten by
# accident when common.py was created concurrently; this is a reconstruction from its use in
# recorder.py (``EXECUTORS``, ``run_node(node_cls, args)``). Please check and adjust it.

#: Executor kinds a node may ask for through an ``executor_kind`` attribute.
EXECUTORS = ("single", "events")


def _executor_of_kind(kind: str) -> rclpy.executors.Executor:
    """``single``: SingleThreadedExecutor; ``events``: rclpy.experimental.EventsExecutor."""
    if kind == "events":
        return make_executor()
    return rclpy.executors.SingleThreadedExecutor()


def run_node(node_cls: Callable[[], Node], args: Sequence[str] | None = None) -> int:
    """ros2/demos-style main: init, build ``node_cls()``, spin, clean up; 0 on SIGINT.

    The executor is chosen by the node's ``executor_kind`` attribute (default ``single``). A
    node with a ``close()`` method has it called before it is destroyed. Returns 1 when the
    node cannot be constructed (the error is printed).
    """
    rclpy.init(args=list(args) if args is not None else None)
    node: Node | None = None
    code = 0
    try:
        node = node_cls()
        executor = _executor_of_kind(str(getattr(node, "executor_kind", "single")))
        spin_loop(node, executor, timeout=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception as exc:  # noqa: BLE001 - report a startup failure as exit code 1
        print(f"{getattr(node_cls, '__name__', 'node')}: {exc}", file=sys.stderr, flush=True)
        code = 1
    finally:
        # a second Ctrl-C / SIGTERM must not interrupt close() (the recorder's bag summary)
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        if node is not None:
            close = getattr(node, "close", None)
            if callable(close):
                close()
            node.destroy_node()
        rclpy.try_shutdown()
    return code
