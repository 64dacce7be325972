"""The stop deadline of :mod:`tvsmc_ros.nodes.process`: a process that does not finish within
the deadline after SIGINT dumps its stacks and exits 1, even when the main thread never runs a
Python signal handler (blocked in a lock, as a middleware teardown would be)."""

from __future__ import annotations

import signal
import subprocess
import sys
import textwrap
import time

import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor

from tvsmc_ros.nodes.process import EXECUTOR_SHUTDOWN_S, owned_executor, spin_loop

STUCK = textwrap.dedent(
    """
    import signal, sys, threading
    from tvsmc_ros.nodes.process import StopDeadline

    deadline = StopDeadline(deadline_s={deadline})
    signal.signal(signal.SIGINT, lambda *a: None)  # the stop request is "noticed" ...

    def stuck_in_teardown():
        lock = threading.Lock()
        lock.acquire()
        print("ready", flush=True)
        lock.acquire()  # ... but the main thread never gets out of here

    {body}
    """
)


def _run(code: str, env: dict[str, str] | None = None) -> subprocess.Popen[str]:
    """Start ``python -c code`` and wait for its "ready" line."""
    proc = subprocess.Popen(
        [sys.executable, "-c", code],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )
    assert proc.stdout is not None
    assert proc.stdout.readline().strip() == "ready", proc.stderr.read() if proc.stderr else ""
    return proc


def _start(body: str, deadline: float) -> subprocess.Popen[str]:
    return _run(STUCK.format(deadline=deadline, body=body))


def _interrupt(proc: subprocess.Popen[str], timeout: float) -> tuple[int, str, str, float]:
    """SIGINT ``proc`` and wait for it: (exit code, stdout, stderr, seconds from the signal)."""
    t0 = time.monotonic()
    proc.send_signal(signal.SIGINT)
    try:
        out, err = proc.communicate(timeout=timeout)
    finally:
        proc.kill()
    return proc.returncode, out, err, time.monotonic() - t0


def test_a_stuck_process_dumps_its_stacks_and_exits_1_after_the_deadline() -> None:
    code, _, err, elapsed = _interrupt(_start("stuck_in_teardown()", deadline=1.0), timeout=20.0)
    assert code == 1, err
    assert 0.9 <= elapsed < 10.0, elapsed
    assert "Timeout" in err and "stuck_in_teardown" in err, err  # faulthandler's dump


def test_no_signal_no_deadline() -> None:
    proc = _start("stuck_in_teardown()", deadline=0.5)
    with pytest.raises(subprocess.TimeoutExpired):
        proc.wait(timeout=2.0)  # without a stop request nothing is armed
    proc.kill()
    proc.communicate()


def test_close_restores_the_previous_wakeup_fd() -> None:
    from tvsmc_ros.nodes.process import StopDeadline

    before = signal.set_wakeup_fd(-1)
    signal.set_wakeup_fd(before)
    d = StopDeadline(deadline_s=60.0)
    d.close()
    assert signal.set_wakeup_fd(before) == before
    assert not d.armed.is_set()


class _RecordingExecutor(SingleThreadedExecutor):
    """A real executor that notes its shutdown calls."""

    def __init__(self) -> None:
        super().__init__()
        self.shutdowns: list[float | None] = []

    def shutdown(self, timeout_sec: float | None = None) -> bool:
        self.shutdowns.append(timeout_sec)
        return super().shutdown(timeout_sec)


def test_owned_executor_is_shut_down_before_the_node_is_destroyed(rclpy_context) -> None:
    """D22: the executor is shut down when its block ends, also when the block raises, so
    ``run_node`` destroys the node only after the executor let go of it."""
    node = rclpy.create_node("test_owned_executor")
    try:
        executor = _RecordingExecutor()
        with owned_executor(executor) as ex:
            assert ex is executor
            spin_loop(node, ex, done=lambda: True)
            assert executor.shutdowns == []
        assert executor.shutdowns == [EXECUTOR_SHUTDOWN_S]
        failing = _RecordingExecutor()
        with pytest.raises(ValueError, match="boom"), owned_executor(failing):
            raise ValueError("boom")
        assert failing.shutdowns == [EXECUTOR_SHUTDOWN_S]
    finally:
        node.destroy_node()


# A real rclpy node whose destroy_node() blocks in native code with the GIL held (the D22 hang,
# stood in for by ctypes.PyDLL's sleep), run by run_node and stopped with SIGINT.
HUNG_TEARDOWN = textwrap.dedent(
    """
    import ctypes, sys
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from tvsmc_ros.nodes import process

    process.STOP_DEADLINE_S = {deadline}

    class HangsInTeardown(Node):
        def __init__(self):
            super().__init__("hangs_in_teardown")
            self.said = False

        def poll(self):  # runs inside spin_loop: its SIGINT handler is installed
            if not self.said:
                self.said = True
                print("ready", flush=True)

        def close(self):
            print("closed", flush=True)

        def destroy_node(self):
            ctypes.PyDLL("libc.so.6").sleep(60)

    def spin(node):
        process.spin_loop(node, SingleThreadedExecutor(), poll=node.poll, timeout=0.05)

    sys.exit(process.run_node("hangs_in_teardown", HangsInTeardown, spin=spin))
    """
)


def test_a_hung_middleware_teardown_ends_with_the_runs_own_code(ros_env) -> None:
    """D22: once close() has returned, a teardown stuck in native code (GIL held) is ended at
    the stop deadline with the run's exit code (0), after a dump that names where it hung."""
    proc = _run(HUNG_TEARDOWN.format(deadline=2.0), env=ros_env)
    code, out, err, elapsed = _interrupt(proc, timeout=30.0)
    assert code == 0, err
    assert "closed" in out
    assert 0.9 <= elapsed < 10.0, elapsed
    assert "Timeout" in err and "destroy_node" in err, err  # the dump says where
