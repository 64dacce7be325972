"""Scheduling helpers of the realtime loops (tvsmc_ros.nodes.realtime), in a child process so
that the test session's own threads keep their scheduling."""

from __future__ import annotations

import subprocess
import sys
import textwrap

CHILD = textwrap.dedent(
    """
    import os, sys, threading
    from tvsmc_ros.nodes.realtime import realtime_scheduling, shorten_gil_switch_interval

    assert realtime_scheduling(0) is None and os.sched_getscheduler(0) == os.SCHED_OTHER
    out = {}

    def loop_thread():
        out["refused"] = realtime_scheduling(20)
        out["policy"] = os.sched_getscheduler(0)

    t = threading.Thread(target=loop_thread)
    t.start()
    t.join()
    main_policy = os.sched_getscheduler(0)
    shorten_gil_switch_interval(2e-4)
    print(out["refused"] is None, out["policy"] == os.SCHED_FIFO,
          main_policy == os.SCHED_OTHER, sys.getswitchinterval() <= 2e-4)
    print(out["refused"])
    """
)


def test_fifo_applies_to_the_calling_thread_only_or_is_refused_with_a_reason() -> None:
    res = subprocess.run(
        [sys.executable, "-c", CHILD], capture_output=True, text=True, timeout=60
    )
    assert res.returncode == 0, res.stderr
    flags, reason = res.stdout.splitlines()[:2]
    granted, fifo, main_untouched, gil = (f == "True" for f in flags.split())
    assert main_untouched and gil
    if granted:  # root / CAP_SYS_NICE: the loop thread alone is SCHED_FIFO
        assert fifo and reason == "None"
    else:  # refused: the thread keeps normal scheduling and the reason says what is needed
        assert not fifo and "CAP_SYS_NICE" in reason, reason
