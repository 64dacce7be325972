"""Scheduling of the realtime loops (Linux): timer slack, SCHED_FIFO priority, GIL hand-off.

What a realtime loop in CPython on a general-purpose kernel can do for its timing, each step
optional and reported when refused:

* ``lower_timer_slack``: the kernel may delay a sleeping thread's wake-up by its timer slack
  (50 µs by default); 1 µs makes ``sleep`` until a deadline precise.
* ``process_realtime_scheduling(priority)``: ``SCHED_FIFO`` at ``priority`` (1-99) for
  *every thread of the process* at the time of the call (``/proc/self/task``, like
  ``chrt -a -p``), the middleware's included; threads started later inherit it
  (``pthread_create``'s default). This is what the nodes' ``realtime_priority`` does (50 by
  default, as ros2_control's controller manager's ``thread_priority``): a state reaches the
  controller, and a command the plant, through Fast DDS's receive threads and the executor
  thread, so all of them are on the control path. Needs CAP_SYS_NICE or an ``rtprio`` limit
  (``/etc/security/limits.conf``); without them it is refused and the process runs at normal
  priority. The kernel's RT throttling (``sched_rt_runtime_us``, 95 % by default) keeps a
  runaway FIFO thread from freezing the machine. Measured (``bench/bench_realtime.py``, 4
  interleaved pairs, priority 10): with every thread of plant and controller under
  SCHED_FIFO, 98.3-99.7 % of the periods on time and a p99 period error 0.40-0.75x the bare
  timer's, against 93.2-97.0 % and 0.93-1.68x with only the plant's loop thread and the
  controller's executor thread (docs/ARCHITECTURE.md, session 11). The one-thread variant
  used before that was removed in session 13 (no caller left).
* ``process_nice(increment)``: the opposite for a process off the loop's critical path (the
  lockstep trajectory node, which publishes its windows 100 steps ahead of need): every thread
  ``increment`` nicer (``renice``), so that on a loaded machine the plant and the controller
  get the CPU first (session 14: faster in 4 of 5 interleaved pairs of ``bench_lockstep.py``).
  Raising niceness needs no privilege.
* ``GIL_SWITCH_INTERVAL_S``: a thread waiting for the GIL asks the holder to drop it after
  ``sys.getswitchinterval()`` (5 ms by default); a 1 kHz loop sharing its process with an
  executor thread needs the hand-off well under a period.
"""

from __future__ import annotations

import ctypes
import os
import sys
from collections.abc import Callable
from typing import Protocol

__all__ = [
    "GIL_SWITCH_INTERVAL_S",
    "lower_timer_slack",
    "process_nice",
    "process_realtime_scheduling",
    "request_realtime_priority",
    "shorten_gil_switch_interval",
]

GIL_SWITCH_INTERVAL_S = 2e-4
"""GIL hand-off request delay for processes with a realtime loop [s] (CPython default 5e-3)."""


def lower_timer_slack(slack_ns: int = 1000) -> None:
    """Lower this thread's timer slack [ns] (Linux prctl PR_SET_TIMERSLACK; no-op elsewhere)."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(29, ctypes.c_ulong(slack_ns), 0, 0, 0)  # 29 = PR_SET_TIMERSLACK
    except (OSError, AttributeError):
        pass


def _fifo_available() -> bool:
    return hasattr(os, "sched_setscheduler") and hasattr(os, "SCHED_FIFO")


_UNAVAILABLE = "SCHED_FIFO is not available on this platform"


def _set_fifo(tid: int, priority: int) -> str | None:
    """SCHED_FIFO at ``priority`` for thread ``tid`` (0: the calling one): None, or why it was
    refused. ProcessLookupError (the thread has ended) is the caller's to handle."""
    try:
        os.sched_setscheduler(tid, os.SCHED_FIFO, os.sched_param(int(priority)))
    except ProcessLookupError:
        raise
    except PermissionError:
        return (
            f"SCHED_FIFO priority {priority} refused (needs CAP_SYS_NICE or an rtprio limit); "
            "running at normal priority"
        )
    except OSError as exc:
        return f"SCHED_FIFO priority {priority} refused ({exc}); running at normal priority"
    return None


def process_realtime_scheduling(priority: int) -> tuple[str | None, int]:
    """Put every thread of this process under SCHED_FIFO at ``priority`` (1-99); 0 leaves
    them alone. Linux only (``/proc/self/task``).

    Returns (None, threads set) on success, else (why it was refused, threads set before the
    refusal). A thread that ends while this runs is skipped; a refusal (no CAP_SYS_NICE nor
    rtprio limit) comes at the first thread, so the process keeps its normal scheduling.
    """
    if priority <= 0:
        return None, 0
    if not _fifo_available():
        return _UNAVAILABLE, 0
    return _every_thread(lambda tid: _set_fifo(tid, priority), "running at normal priority")


def _every_thread(apply: Callable[[int], str | None], unchanged: str) -> tuple[str | None, int]:
    """``apply(tid)`` to every thread of this process (``/proc/self/task``) until one refuses
    (returns why); a thread that ends meanwhile is skipped. Returns (None or the refusal,
    threads done); ``unchanged`` ends the message when the threads cannot be listed."""
    try:
        tids = sorted(int(t) for t in os.listdir("/proc/self/task"))
    except OSError as exc:
        return f"cannot list this process's threads ({exc}); {unchanged}", 0
    done = 0
    for tid in tids:
        try:
            refused = apply(tid)
        except ProcessLookupError:
            continue  # the thread has ended
        if refused is not None:
            return refused, done
        done += 1
    return None, done


def process_nice(increment: int) -> tuple[str | None, int]:
    """Make every thread of this process ``increment`` nicer (Linux: niceness is per thread,
    ``/proc/self/task``; threads started later inherit it); 0 leaves them alone.

    Returns (None, threads changed), else (why it failed, threads changed before). Niceness
    stops at 19; a thread that ends meanwhile is skipped.
    """
    if increment <= 0:
        return None, 0

    def renice(tid: int) -> str | None:
        try:
            now = os.getpriority(os.PRIO_PROCESS, tid)
            os.setpriority(os.PRIO_PROCESS, tid, min(now + increment, 19))
        except ProcessLookupError:
            raise
        except OSError as exc:
            return f"niceness +{increment} refused ({exc})"
        return None

    return _every_thread(renice, "niceness unchanged")


class _Logger(Protocol):
    def info(self, message: str) -> object: ...

    def warning(self, message: str) -> object: ...


def request_realtime_priority(priority: int, logger: _Logger) -> bool:
    """:func:`process_realtime_scheduling`, logged: an info line with the number of threads
    when granted, a warning with the reason when refused. True when granted."""
    if priority <= 0:
        return False
    refused, threads = process_realtime_scheduling(priority)
    if refused is not None:
        logger.warning(f"process: {refused}")
        return False
    logger.info(
        f"process: SCHED_FIFO priority {priority} for its {threads} threads (the middleware's "
        "included; threads started later inherit it)"
    )
    return True


def shorten_gil_switch_interval(interval_s: float = GIL_SWITCH_INTERVAL_S) -> None:
    """Make a thread waiting for the GIL get it within ``interval_s`` [s] (process-wide)."""
    if sys.getswitchinterval() > interval_s:
        sys.setswitchinterval(interval_s)
