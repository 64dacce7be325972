"""A timer that ends the process with a chosen exit code, with no Python code left to run.

Used by :mod:`tvsmc_ros.nodes.process` to bound the middleware's teardown (RELIABILITY.md
D22): when ``destroy_node()`` blocks inside native code, possibly holding the GIL, no Python
thread, signal handler or ``threading.Timer`` can run, and ``faulthandler`` can only exit
with code 1. A POSIX timer (``timer_create``) with ``SIGEV_THREAD`` notification makes
glibc start a *native* thread at expiry that calls the notify function with the timer's
``sigval``; with ``_exit`` as the function and the exit code as the value, the process ends
with that code (no atexit handlers, no stdio flush: flush before arming).

Linux with glibc (``timer_create`` in libc since 2.34, librt before); elsewhere
:func:`arm_exit_timer` returns None and the caller keeps its fallback.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import sys

__all__ = ["ExitTimer", "arm_exit_timer"]

_CLOCK_MONOTONIC = 1
_SIGEV_THREAD = 2


class _Sigval(ctypes.Union):
    _fields_ = [("sival_int", ctypes.c_int), ("sival_ptr", ctypes.c_void_p)]


class _SigevThread(ctypes.Structure):
    _fields_ = [("function", ctypes.c_void_p), ("attribute", ctypes.c_void_p)]


class _SigevUn(ctypes.Union):
    _fields_ = [("pad", ctypes.c_int * 12), ("tid", ctypes.c_int), ("thread", _SigevThread)]


class _Sigevent(ctypes.Structure):
    """glibc's ``struct sigevent`` (64 bytes on 64-bit Linux)."""

    _fields_ = [
        ("sigev_value", _Sigval),
        ("sigev_signo", ctypes.c_int),
        ("sigev_notify", ctypes.c_int),
        ("sigev_un", _SigevUn),
    ]


class _Timespec(ctypes.Structure):
    _fields_ = [("tv_sec", ctypes.c_long), ("tv_nsec", ctypes.c_long)]


class _Itimerspec(ctypes.Structure):
    _fields_ = [("it_interval", _Timespec), ("it_value", _Timespec)]


class ExitTimer:
    """An armed exit timer; :meth:`cancel` disarms it (idempotent)."""

    def __init__(self, lib: ctypes.CDLL, timer_id: ctypes.c_void_p) -> None:
        self._lib = lib
        self._id: ctypes.c_void_p | None = timer_id

    def cancel(self) -> None:
        """Disarm and delete the timer."""
        if self._id is not None:
            self._lib.timer_delete(self._id)
            self._id = None


def _libs() -> list[ctypes.CDLL]:
    libs = []
    for name in ("c", "rt"):
        path = ctypes.util.find_library(name)
        if path is not None:
            try:
                libs.append(ctypes.CDLL(path, use_errno=True))
            except OSError:
                continue
    return libs


def arm_exit_timer(seconds: float, code: int) -> ExitTimer | None:
    """End this process with exit status ``code`` after ``seconds`` [s] (CLOCK_MONOTONIC),
    whatever its threads are doing then; None when the platform cannot (nothing armed).

    Parameters
    ----------
    seconds : float
        Delay, > 0 [s].
    code : int
        Exit status, 0..255.
    """
    if not sys.platform.startswith("linux") or seconds <= 0 or not 0 <= code <= 255:
        return None
    libs = _libs()
    libc = next((lib for lib in libs if hasattr(lib, "_exit")), None)
    timer_lib = next((lib for lib in libs if hasattr(lib, "timer_create")), None)
    if libc is None or timer_lib is None:
        return None
    if ctypes.sizeof(_Sigevent) != 64 or ctypes.sizeof(ctypes.c_void_p) != 8:
        return None  # not the 64-bit glibc layout this was written for
    timer_lib.timer_create.argtypes = [ctypes.c_int, ctypes.c_void_p, ctypes.c_void_p]
    timer_lib.timer_settime.argtypes = [
        ctypes.c_void_p,
        ctypes.c_int,
        ctypes.c_void_p,
        ctypes.c_void_p,
    ]
    timer_lib.timer_delete.argtypes = [ctypes.c_void_p]
    sev = _Sigevent()
    sev.sigev_notify = _SIGEV_THREAD
    sev.sigev_value.sival_ptr = code  # the whole register: _exit(int) reads its low 32 bits
    sev.sigev_un.thread.function = ctypes.cast(libc._exit, ctypes.c_void_p).value
    sev.sigev_un.thread.attribute = None
    timer_id = ctypes.c_void_p()
    if timer_lib.timer_create(_CLOCK_MONOTONIC, ctypes.byref(sev), ctypes.byref(timer_id)) != 0:
        return None
    whole = int(seconds)
    spec = _Itimerspec()
    spec.it_value.tv_sec = whole
    spec.it_value.tv_nsec = int(round((seconds - whole) * 1e9))
    if timer_lib.timer_settime(timer_id, 0, ctypes.byref(spec), None) != 0:
        timer_lib.timer_delete(timer_id)
        return None
    return ExitTimer(timer_lib, timer_id)
