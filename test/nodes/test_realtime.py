"""Scheduling helpers of the realtime loops (tvsmc_ros.nodes.realtime), in a child process so
that the test session's own threads keep their scheduling."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import textwrap

GIL_CHILD = textwrap.dedent(
    """
    import sys
    from tvsmc_ros.nodes.realtime import GIL_SWITCH_INTERVAL_S, shorten_gil_switch_interval

    before = sys.getswitchinterval()
    shorten_gil_switch_interval()
    shortened = sys.getswitchinterval()
    shorten_gil_switch_interval(1.0)  # never lengthens it
    print(before, shortened, sys.getswitchinterval(), GIL_SWITCH_INTERVAL_S)
    """
)


def test_gil_switch_interval_is_shortened_never_lengthened() -> None:
    res = subprocess.run(
        [sys.executable, "-c", GIL_CHILD], capture_output=True, text=True, timeout=60
    )
    assert res.returncode == 0, res.stderr
    before, shortened, after, wanted = (float(x) for x in res.stdout.split())
    assert before == 5e-3  # CPython's default, so the call has something to do
    assert abs(shortened - wanted) < 1e-9 and after == shortened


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
