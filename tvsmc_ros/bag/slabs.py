"""Shared-memory slabs that carry a worker process's decoded arrays to the parent.

The parallel column reader (:mod:`tvsmc_ros.bag.columns`) decodes batches of chunks in forked
workers. Returned through the pool's pipe, every array is pickled, written through the pipe in
64 KiB pieces, read and unpickled: on a 1-hour bag that hand-over took about 40 % of the
parallel read's wall time (docs/ARCHITECTURE.md, Performance, session 12). Instead, each batch
in flight owns a *slab*: an anonymous shared mapping made before the workers are forked. The
worker copies the arrays of its result into the slab and returns only their places
(:class:`SlabRef`); the parent rebuilds them as views of the slab (or copies, for arrays it
keeps beyond the hand-over) and frees the slab for the next batch once it has taken the rows.

An array that does not fit in what is left of its slab, is smaller than :data:`MIN_BYTES` or
holds Python objects stays in the pickled result, so a result of any size is carried whole.
Memory order is kept: a Fortran-ordered array comes back Fortran-ordered, as pickle returns it.
"""

from __future__ import annotations

import mmap
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

__all__ = ["MIN_BYTES", "SlabRef", "Slabs"]

MIN_BYTES = 512
"""Arrays smaller than this stay in the pickled result [bytes] (a slab's place costs about
as much to pickle as the array itself)."""
_ALIGN = 64


@dataclass(frozen=True)
class SlabRef:
    """Where an array of a worker's result lies in its slab.

    Attributes
    ----------
    offset : int
        Byte offset in the slab.
    shape : tuple of int
        Array shape.
    dtype : numpy.dtype
        Element type.
    fortran : bool
        Fortran (column-major) order, else C order.
    """

    offset: int
    shape: tuple[int, ...]
    dtype: np.dtype
    fortran: bool


class Slabs:
    """``count`` shared slabs of ``size`` bytes each, inherited by forked workers.

    Parameters
    ----------
    count : int
        Slabs: one per batch in flight.
    size : int
        Bytes per slab.
    """

    def __init__(self, count: int, size: int) -> None:
        if count < 1 or size < 1:
            raise ValueError(f"slabs: count {count} and size {size} must be positive")
        self.size = int(size)
        self._maps = [mmap.mmap(-1, self.size) for _ in range(count)]  # MAP_SHARED, anonymous

    @property
    def count(self) -> int:
        """Number of slabs."""
        return len(self._maps)

    def pack(self, slot: int, obj: object) -> object:
        """Worker side: ``obj`` (nested lists, tuples and dicts) with its arrays copied into
        slab ``slot`` and replaced by :class:`SlabRef`; what does not fit stays as it is."""
        buf = self._maps[slot]
        pos = 0

        def put(a: np.ndarray) -> object:
            nonlocal pos
            if a.nbytes < MIN_BYTES or a.dtype.hasobject:
                return a
            fortran = bool(a.flags.f_contiguous and not a.flags.c_contiguous)
            start = -(-pos // _ALIGN) * _ALIGN
            if start + a.nbytes > self.size:
                return a
            dst = np.ndarray(
                a.shape, a.dtype, buffer=buf, offset=start, order="F" if fortran else "C"
            )
            dst[...] = a
            pos = start + a.nbytes
            return SlabRef(start, tuple(a.shape), a.dtype, fortran)

        return _walk(obj, lambda x: put(x) if isinstance(x, np.ndarray) else x)

    def unpack(self, slot: int, obj: object, *, copy: bool) -> object:
        """Parent side: ``obj`` with every :class:`SlabRef` replaced by its array, a view of
        slab ``slot`` (valid until the slab is packed again) or, with ``copy``, a copy."""
        buf = self._maps[slot]

        def get(r: SlabRef) -> np.ndarray:
            view = np.ndarray(
                r.shape, r.dtype, buffer=buf, offset=r.offset, order="F" if r.fortran else "C"
            )
            return view.copy(order="K") if copy else view

        return _walk(obj, lambda x: get(x) if isinstance(x, SlabRef) else x)


def _walk(obj: object, leaf: Callable[[object], object]) -> object:
    """``obj`` rebuilt with ``leaf`` applied to everything but lists, tuples and dicts."""
    if isinstance(obj, list):
        return [_walk(x, leaf) for x in obj]
    if type(obj) is tuple:
        return tuple(_walk(x, leaf) for x in obj)
    if isinstance(obj, dict):
        return {k: _walk(v, leaf) for k, v in obj.items()}
    return leaf(obj)
