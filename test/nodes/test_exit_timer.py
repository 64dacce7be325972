"""exit_timer: a native timer ends the process with a chosen code, GIL held or not."""

from __future__ import annotations

import subprocess
import sys
import textwrap
import time

import pytest

from tvsmc_ros.nodes.exit_timer import arm_exit_timer

# Blocks in native code *holding the GIL* (ctypes.PyDLL does not release it), as a middleware
# teardown inside a pybind11 call would: no Python thread or signal handler can run.
BLOCKED = textwrap.dedent(
    """
    import ctypes, sys
    from tvsmc_ros.nodes.exit_timer import arm_exit_timer

    timer = arm_exit_timer({seconds}, {code})
    print("armed" if timer is not None else "refused", flush=True)
    {before_block}
    ctypes.PyDLL("libc.so.6").sleep(30)
    print("not reached", flush=True)
    """
)


def _run(seconds: float, code: int, before_block: str = "") -> tuple[int, str, float]:
    src = BLOCKED.format(seconds=seconds, code=code, before_block=before_block)
    t0 = time.monotonic()
    done = subprocess.run([sys.executable, "-c", src], capture_output=True, text=True, timeout=25.0)
    return done.returncode, done.stdout, time.monotonic() - t0


@pytest.mark.parametrize("code", [0, 3, 1])
def test_ends_a_process_blocked_with_the_gil_held_with_the_code(code: int) -> None:
    rc, out, elapsed = _run(0.5, code)
    assert out.splitlines() == ["armed"], out
    assert rc == code
    assert elapsed < 10.0  # not the 30 s sleep


def test_cancel_disarms() -> None:
    rc, out, elapsed = _run(
        0.3,
        7,
        before_block="timer.cancel(); timer.cancel(); import time; time.sleep(0.8); sys.exit(0)",
    )
    assert (rc, out.splitlines()) == (0, ["armed"])


@pytest.mark.parametrize(("seconds", "code"), [(0.0, 0), (-1.0, 0), (1.0, 256), (1.0, -1)])
def test_refuses_a_bad_delay_or_code(seconds: float, code: int) -> None:
    assert arm_exit_timer(seconds, code) is None
