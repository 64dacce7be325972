"""Scheduling helpers of the realtime loops (tvsmc_ros.nodes.realtime), in a child process so
that the test session's own threads keep their scheduling."""

from __future__ import annotations

import os
import shutil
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


PROCESS_CHILD = textwrap.dedent(
    """
    import os, threading
    from tvsmc_ros.nodes.realtime import process_realtime_scheduling

    def policies():  # by thread id; a thread that has just ended may still be listed
        out = {}
        for t in os.listdir("/proc/self/task"):
            try:
                out[int(t)] = os.sched_getscheduler(int(t))
            except ProcessLookupError:
                pass
        return out

    assert process_realtime_scheduling(0) == (None, 0)
    assert set(policies().values()) == {os.SCHED_OTHER}
    release = threading.Event()
    before = [threading.Thread(target=release.wait, daemon=True) for _ in range(3)]
    for t in before:
        t.start()
    refused, n = process_realtime_scheduling(20)
    got = {}
    later = threading.Thread(target=lambda: got.update(policy=os.sched_getscheduler(0)))
    later.start()
    later.join()
    now = policies()
    release.set()
    for t in before:
        t.join()
    print(refused is None, n, len(now), sorted(set(now.values())) == [os.SCHED_FIFO],
          set(now.values()) == {os.SCHED_OTHER}, got["policy"] == os.SCHED_FIFO)
    print(refused)
    """
)


def _process_child(*prefix: str) -> tuple[list[str], str]:
    res = subprocess.run(
        [*prefix, sys.executable, "-c", PROCESS_CHILD], capture_output=True, text=True, timeout=60
    )
    assert res.returncode == 0, res.stderr
    flags, reason = res.stdout.splitlines()[:2]
    return flags.split(), reason


def _assert_refused(flags: list[str], reason: str) -> None:
    granted, n, _threads, _all_fifo, all_other, later_fifo = flags
    assert granted == "False" and n == "0" and all_other == "True" and later_fifo == "False"
    assert "CAP_SYS_NICE" in reason, reason


def test_process_fifo_applies_to_every_thread_and_is_inherited_or_is_refused() -> None:
    """Every thread of the process (4 here: main and 3 waiting), and one started after;
    refused: none of them changes and the reason says what is needed."""
    flags, reason = _process_child()
    granted, n, threads, all_fifo, _all_other, later_fifo = flags
    if granted == "True":  # root / CAP_SYS_NICE
        # (``threads`` may count the later thread while it ends: not compared with n)
        assert int(n) >= 4 and int(threads) >= 4, flags
        assert all_fifo == "True" and later_fifo == "True", flags
    else:
        _assert_refused(flags, reason)


def test_process_fifo_without_cap_sys_nice_is_refused_and_changes_nothing() -> None:
    """The refusal, also where this suite runs as root: the child runs without CAP_SYS_NICE
    (util-linux ``setpriv``, dropped from the bounding set; no rtprio limit either)."""
    if os.geteuid() != 0:
        _assert_refused(*_process_child())  # already without the capability
        return
    setpriv = shutil.which("setpriv")
    assert setpriv, "setpriv (util-linux) is needed to drop CAP_SYS_NICE for this test"
    _assert_refused(*_process_child(setpriv, "--bounding-set", "-sys_nice"))
