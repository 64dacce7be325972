"""Page-level memory hints for the bag reader: numpy's huge-page advice off, page tables filled
ahead of the writes.

**Huge-page advice.**

On Linux numpy calls ``madvise(MADV_HUGEPAGE)`` on every array of 4 MiB or more (numpy's
"madvise hugepage" global state, set at import from ``NUMPY_MADVISE_HUGEPAGE``). Where the
kernel's ``transparent_hugepage/defrag`` is ``madvise`` (the default of Debian 12 and most
distributions), the first touch of such an array may stall while the kernel compacts memory
synchronously to find free 2 MiB pages. The bag reader and the analysis fill and scan hundreds
of MB of fresh columns: on this project's 2-CPU machines, the read and metrics of a 1-hour bag
took 1.4-1.9x the time with the advice than without it (docs/ARCHITECTURE.md, Performance,
session 12), the compaction stalls varying from one run to the next.

:func:`no_hugepage_advice` turns the advice off for a block and restores it after. It changes
nothing when the user set ``NUMPY_MADVISE_HUGEPAGE`` (their choice wins) or when numpy has no
such switch. The setting is per process and only a hint to the kernel: values never depend on
it. Worker processes forked inside the block inherit it. Blocks may overlap, nested or in
several threads: the first to enter turns the advice off, the last to leave restores it.

**Prefaulting** (:func:`prefault`). The reader fills hundreds of MB of fresh columns, and each
first write to a 4 KiB page traps into the kernel: on this project's machines 0.81-0.87 s per
GB of columns. ``madvise(MADV_POPULATE_WRITE)`` (Linux 5.14) fills the page tables of a range
in one call, 0.42-0.44 s per GB here, without touching the contents (docs/ARCHITECTURE.md,
Performance, session 14). The columns ask for it a few MiB ahead of their writes, so memory
stays what the rows use. Where the call is refused (another OS, an older kernel) it is not
tried again and the pages fault in on first write as before: values never depend on it.
"""

from __future__ import annotations

import ctypes
import mmap
import os
import queue
import sys
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager

import numpy as np

__all__ = ["ENV", "no_hugepage_advice", "prefault", "prefault_later"]

ENV = "NUMPY_MADVISE_HUGEPAGE"
_LOCK = threading.Lock()
_inside = 0
"""Blocks entered and not yet left, in all threads."""
_saved = True
"""The advice before the first of them."""


def _switch() -> Callable[[bool], bool] | None:
    """numpy's setter of the advice (returns the previous state), or None."""
    for core in ("_core", "core"):  # numpy 2 | numpy 1
        multiarray = getattr(getattr(np, core, None), "multiarray", None)
        setter = getattr(multiarray, "_set_madvise_hugepage", None)
        if callable(setter):
            return setter  # type: ignore[no-any-return]
    return None


@contextmanager
def no_hugepage_advice() -> Iterator[bool]:
    """Within the block numpy gives large arrays no huge-page advice.

    Yields
    ------
    bool
        Whether the advice was changed (False when ``NUMPY_MADVISE_HUGEPAGE`` is set or numpy
        has no switch for it).
    """
    global _inside, _saved
    setter = None if ENV in os.environ else _switch()
    if setter is None:
        yield False
        return
    with _LOCK:
        if _inside == 0:
            _saved = bool(setter(False))
        _inside += 1
    try:
        yield True
    finally:
        with _LOCK:
            _inside -= 1
            if _inside == 0:
                setter(_saved)


MADV_POPULATE_WRITE = getattr(mmap, "MADV_POPULATE_WRITE", 23)
"""Linux's ``madvise`` advice number (``<linux/mman.h>``; Python's mmap module names it from
3.13 on)."""
_PAGE = mmap.PAGESIZE
_madvise: Callable[[int, int, int], int] | None = None
_usable = sys.platform.startswith("linux")
"""False once ``madvise`` is missing or refused the advice: no further attempt."""


def _libc_madvise() -> Callable[[int, int, int], int] | None:
    global _madvise, _usable
    if _madvise is None and _usable:
        try:
            fn = ctypes.CDLL(None, use_errno=True).madvise
        except (OSError, AttributeError):
            _usable = False
            return None
        fn.argtypes = [ctypes.c_void_p, ctypes.c_size_t, ctypes.c_int]
        fn.restype = ctypes.c_int
        _madvise = fn
    return _madvise if _usable else None


def prefault(address: int, nbytes: int) -> bool:
    """Fill the page tables of ``[address, address + nbytes)`` for writing, contents unchanged.

    The range is widened to whole pages (the pages around it are the caller's own mapping:
    the call changes no byte of them either). ctypes releases the GIL for the call.

    Parameters
    ----------
    address : int
        First byte [address]; any alignment.
    nbytes : int
        Length [bytes]; nothing is done for 0 or less.

    Returns
    -------
    bool
        Whether the kernel took the advice (False: the pages fault in on first write).
    """
    global _usable
    fn = _libc_madvise()
    if fn is None or nbytes <= 0:
        return False
    start = address - address % _PAGE
    if fn(start, address + nbytes - start, MADV_POPULATE_WRITE) == 0:
        return True
    _usable = False  # EINVAL before Linux 5.14; any other refusal: stop asking
    return False


_queue: queue.SimpleQueue[tuple[object, int, int]] | None = None
_queue_pid = -1


def _serve(q: queue.SimpleQueue[tuple[object, int, int]]) -> None:
    while True:
        _owner, address, nbytes = q.get()
        prefault(address, nbytes)
        del _owner  # (the array stays alive until its range is done)


def prefault_later(owner: object, address: int, nbytes: int) -> None:
    """:func:`prefault` on a background thread (one per process, started on first use), so the
    kernel's page work runs on another CPU while the caller goes on; the caller's writes that
    come first simply fault as before. ``owner`` (the array) is kept alive until its range
    is done."""
    global _queue, _queue_pid
    if not _usable or nbytes <= 0:
        return
    with _LOCK:
        if _queue is None or _queue_pid != os.getpid():  # (a forked child has no thread)
            _queue, _queue_pid = queue.SimpleQueue(), os.getpid()
            threading.Thread(target=_serve, args=(_queue,), name="prefault", daemon=True).start()
        q = _queue
    q.put((owner, address, nbytes))
