"""numpy's transparent-huge-page advice, turned off while a bag is read and analysed.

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
"""

from __future__ import annotations

import os
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager

import numpy as np

__all__ = ["ENV", "no_hugepage_advice"]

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
