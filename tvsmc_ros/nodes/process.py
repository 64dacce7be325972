"""The life of a node process: start, spin, stop on SIGINT/SIGTERM, tear down, exit code.

Every executable (plant, trajectory, controller, recorder) is ``run_node(name, NodeClass)``:
ros2/demos-style (init, build, spin, ``KeyboardInterrupt``/``ExternalShutdownException`` are a
normal stop, ``try_shutdown``), with the project's rules:

* a parameters file that cannot be loaded, or a node that refuses its parameters, is one line
  ``<name>: cannot start: <reason>`` on stderr and exit code 2 (no traceback);
* SIGINT and SIGTERM set a flag that the spin loop checks between ``spin_once`` calls
  (never an exception inside a control step, see :func:`spin_loop`); a second signal during
  teardown is ignored so that ``close()`` (the recorder's bag summary) always completes;
* **stop deadline**: a process that has not exited :data:`STOP_DEADLINE_S` seconds after the
  first stop signal writes the stack of every thread to stderr (its log) and exits with code 1
  (``faulthandler``). A signal is noticed by a helper thread through ``signal.set_wakeup_fd``,
  so the deadline holds even when the main thread is stuck inside native code (middleware
  teardown) and no Python signal handler can run. ``tvsmc run`` and the tests wait longer than
  the deadline before they SIGKILL, so a hang leaves its stacks in the log instead of a bare
  ``exit -9``;
* every executor is shut down (:func:`owned_executor`) before the node is destroyed, so no
  middleware thread can still call into it while ``destroy_node()`` runs (RELIABILITY.md D22);
* **middleware teardown bound**: once ``close()`` has returned, the node's own work is done and
  only rclpy/rmw's teardown (``destroy_node()``, ``try_shutdown()``, interpreter exit) is left.
  That teardown was seen to hang inside native code (D22), where faulthandler can only exit 1.
  :func:`bound_middleware_teardown` arms a native exit timer
  (:mod:`tvsmc_ros.nodes.exit_timer`) that ends the process with the run's own exit code
  when the stop deadline runs out (at least :data:`TEARDOWN_MIN_S` after ``close()``), after
  a dump of the Python stacks at :data:`TEARDOWN_DUMP_S` (the log says where it hung).

Exit codes: 0 normal stop (also when only the middleware's teardown hung and was cut short), 1
runtime failure or stop deadline missed before ``close()`` returned, 2 cannot start.
"""

from __future__ import annotations

import faulthandler
import signal
import socket
import sys
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from typing import TypeVar

import rclpy
import yaml
from rclpy._rclpy_pybind11 import RCLError
from rclpy.exceptions import ParameterException
from rclpy.executors import Executor, ExternalShutdownException
from rclpy.node import Node

from tvsmc_ros.core.config import ConfigError
from tvsmc_ros.nodes.exit_timer import ExitTimer, arm_exit_timer

__all__ = [
    "STARTUP_ERRORS",
    "STOP_DEADLINE_S",
    "StopDeadline",
    "TEARDOWN_DUMP_S",
    "TEARDOWN_MIN_S",
    "bound_middleware_teardown",
    "params_file_problem",
    "run_node",
    "spin_loop",
    "startup_failure",
]

#: Seconds from the first SIGINT/SIGTERM to a forced exit with stack dump (code 1). A clean
#: stop takes well under 1 s; callers that SIGKILL wait longer (Graph.stop: 10 s or more).
STOP_DEADLINE_S = 8.0

#: Middleware teardown (after ``close()``): Python stacks to the log after this many seconds.
TEARDOWN_DUMP_S = 3.0

#: Middleware teardown: the least time it is given before the exit timer ends the process [s].
TEARDOWN_MIN_S = 1.0

#: Errors that mean "this node cannot start with these parameters": reported in one line.
STARTUP_ERRORS: tuple[type[BaseException], ...] = (
    ConfigError,
    ParameterException,
    RCLError,
    ValueError,
    TypeError,
)

N = TypeVar("N", bound=Node)


class StopDeadline:
    """Arms :func:`faulthandler.dump_traceback_later` as soon as a stop signal reaches the
    process, from a daemon thread woken by ``signal.set_wakeup_fd`` (works while the main
    thread is blocked in native code). Install from the main thread; ``close()`` restores the
    previous wakeup fd (the deadline, once armed, stays armed until the process exits)."""

    def __init__(self, deadline_s: float | None = None) -> None:
        self.deadline_s = STOP_DEADLINE_S if deadline_s is None else deadline_s
        self._armed_at = 0.0
        self._recv, self._send = socket.socketpair()
        self._send.setblocking(False)
        self._old_fd = signal.set_wakeup_fd(self._send.fileno(), warn_on_full_buffer=False)
        self.armed = threading.Event()
        self._thread = threading.Thread(target=self._watch, name="stop_deadline", daemon=True)
        self._thread.start()

    def _watch(self) -> None:
        while True:
            try:
                data = self._recv.recv(64)
            except OSError:
                return
            if not data:  # closed
                return
            if any(b in (signal.SIGINT, signal.SIGTERM) for b in data):
                self.arm()
                return

    def arm(self) -> None:
        """Start the countdown now (idempotent)."""
        if not self.armed.is_set():
            self._armed_at = time.monotonic()
            self.armed.set()
            faulthandler.dump_traceback_later(self.deadline_s, exit=True, file=sys.stderr)

    def remaining(self) -> float:
        """Seconds left before the deadline ends the process (the whole deadline if unarmed)."""
        if not self.armed.is_set():
            return self.deadline_s
        return self.deadline_s - (time.monotonic() - self._armed_at)

    def close(self) -> None:
        signal.set_wakeup_fd(self._old_fd)
        self._send.close()  # wakes the watcher with EOF (or an error): it returns
        self._recv.close()


def bound_middleware_teardown(deadline: StopDeadline, code: int) -> ExitTimer | None:
    """Bound what is left once the node's own work is done (``close()`` returned): rclpy's and
    the middleware's teardown. The process ends with ``code`` when the stop deadline runs out
    (at least :data:`TEARDOWN_MIN_S` [s] from now), after a dump of its Python stacks at
    :data:`TEARDOWN_DUMP_S` (or half that time), whatever its threads are doing then.

    Returns the armed timer, or None where the platform has none; the stop deadline then stays
    as it was (exit 1 with the stacks).
    """
    sys.stdout.flush()
    sys.stderr.flush()  # the timer's _exit flushes nothing
    exit_after = max(TEARDOWN_MIN_S, deadline.remaining())
    timer = arm_exit_timer(exit_after, code)
    if timer is not None:
        # replaces the deadline's pending exit-1 dump: a dump only, the timer ends the process
        faulthandler.dump_traceback_later(
            min(TEARDOWN_DUMP_S, exit_after / 2), exit=False, file=sys.stderr
        )
    return timer


EXECUTOR_SHUTDOWN_S = 1.0
"""Longest wait for an executor's in-flight callbacks when it is shut down [s]."""


@contextmanager
def owned_executor(executor: Executor) -> Iterator[Executor]:
    """``executor`` for a ``with`` block, shut down when the block ends (also on an error).

    An executor left to the garbage collector is destroyed at an arbitrary moment, possibly
    while the node's middleware entities are being torn down; the ``EventsExecutor`` has
    callbacks registered with the middleware's own threads until then. Shutting it down
    first makes the order deterministic: executor, then node (RELIABILITY.md D22).
    """
    try:
        yield executor
    finally:
        executor.shutdown(timeout_sec=EXECUTOR_SHUTDOWN_S)


def spin_loop(
    node: Node,
    executor: Executor,
    *,
    poll: Callable[[], None] | None = None,
    done: Callable[[], bool] | None = None,
    timeout: float = 0.01,
) -> None:
    """Spin ``node`` with ``spin_once(timeout)`` [s] until shutdown, a stop signal or ``done()``.

    ``poll`` runs after every ``spin_once`` (wall-clock work such as resends). SIGINT and SIGTERM
    only set a flag (checked after each ``spin_once``): a ``KeyboardInterrupt`` raised inside a
    JIT-compiled kernel or a publish would surface as a ``SystemError`` half-way through a
    control step. Returns normally on a stop signal, ``KeyboardInterrupt`` and
    ``ExternalShutdownException``.
    """
    stop: list[int] = []

    def request_stop(signum: int, frame: object) -> None:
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


def _default_spin(node: Node) -> None:
    from tvsmc_ros.nodes.common import make_executor

    with owned_executor(make_executor()) as executor:
        spin_loop(node, executor, timeout=0.05)


def run_node(
    name: str,
    node_cls: Callable[[], N],
    args: Sequence[str] | None = None,
    *,
    spin: Callable[[N], None] = _default_spin,
) -> int:
    """The ``main()`` of every node executable; returns the exit code (module docstring).

    ``spin(node)`` runs the node until it should stop (default: :func:`spin_loop` on the
    project's executor). A node with a ``close()`` method has it called before
    ``destroy_node()``, with further stop signals ignored.
    """
    problem = params_file_problem(sys.argv if args is None else args)
    if problem is not None:
        print(f"{name}: cannot start: {problem}", file=sys.stderr, flush=True)
        return 2
    deadline = StopDeadline()
    node: N | None = None
    code = 0
    try:
        rclpy.init(args=list(args) if args is not None else None)
        node = node_cls()
        spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except STARTUP_ERRORS as exc:
        if node is not None:  # the node was running: not a startup problem
            raise
        code = startup_failure(name, exc)
    finally:
        # Every teardown is bounded (also after a stop by ``done()``, without a signal). A
        # second Ctrl-C / SIGTERM must not interrupt close() (the recorder's bag summary).
        deadline.arm()
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        try:
            if node is not None:
                close: Callable[[], None] | None = getattr(node, "close", None)
                if callable(close):
                    close()
                # the node's work is done; an exception in flight will exit 1
                bound_middleware_teardown(deadline, 1 if sys.exc_info()[0] is not None else code)
                node.destroy_node()
            rclpy.try_shutdown()
        finally:
            deadline.close()
    return code
