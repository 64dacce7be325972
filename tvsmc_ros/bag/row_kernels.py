"""Compiled loops over the messages of one layout in a decompressed chunk (numba, optional).

The column reader (:mod:`tvsmc_ros.bag.columns`) reads N messages of one length L that start
at byte offsets ``starts`` of a chunk buffer. With numpy, each check and each value read is a
fancy-indexed gather from a strided view of every byte offset, and messages that are not evenly
spaced are first copied out; these kernels read the messages where they are, one pass per
message: structure words compared, values copied into a fresh contiguous block. Both paths
give the same values (tested); :data:`ENABLED` says whether the compiled one is in use (numba
importable and ``TVSMC_JIT`` not 0, see :mod:`tvsmc_ros.core.jit`; little-endian hosts).

Every kernel first checks that each row ``[start, start + L)`` lies in the buffer and each
offset it reads lies in ``[0, L)`` and raises IndexError otherwise (numba does not check
indexes). Indexes are unsigned inside the loops: numba then skips its negative-index
wraparound, and LLVM turns the byte loads of a word into one load.
"""

from __future__ import annotations

import sys

import numpy as np
from numpy.typing import NDArray

from tvsmc_ros.core.jit import JIT_ENABLED, njit, njit_nogil

__all__ = ["ENABLED", "digits_value", "gather_f8", "gather_int32", "rows_match"]

ENABLED: bool = JIT_ENABLED and sys.byteorder == "little"
"""True when the compiled kernels are used (else the numpy gathers of the column reader);
they assemble little-endian words, so a big-endian host keeps the numpy path."""


@njit
def _check(
    size: int, starts: NDArray[np.int64], length: int, offs: NDArray[np.int64], w: int
) -> None:
    """Rows inside the buffer, ``w``-byte reads at ``offs`` inside a row."""
    if length < 0:
        raise IndexError("negative message length")
    for i in range(starts.shape[0]):
        if starts[i] < 0 or starts[i] + length > size:
            raise IndexError("a message reaches past the end of the chunk")
    for j in range(offs.shape[0]):
        if offs[j] < 0 or offs[j] + w > length:
            raise IndexError("a read lies outside the message")


@njit
def _u64(buf: NDArray[np.uint8], p: np.uint64) -> np.uint64:
    """The little-endian 8-byte word at byte ``p`` (any alignment)."""
    return (
        np.uint64(buf[p])
        | (np.uint64(buf[p + np.uint64(1)]) << np.uint64(8))
        | (np.uint64(buf[p + np.uint64(2)]) << np.uint64(16))
        | (np.uint64(buf[p + np.uint64(3)]) << np.uint64(24))
        | (np.uint64(buf[p + np.uint64(4)]) << np.uint64(32))
        | (np.uint64(buf[p + np.uint64(5)]) << np.uint64(40))
        | (np.uint64(buf[p + np.uint64(6)]) << np.uint64(48))
        | (np.uint64(buf[p + np.uint64(7)]) << np.uint64(56))
    )


@njit_nogil
def rows_match(
    buf: NDArray[np.uint8],
    starts: NDArray[np.int64],
    length: int,
    word_offs: NDArray[np.int64],
    word_mask: NDArray[np.uint64],
    word_ref: NDArray[np.uint64],
    digit_offs: NDArray[np.int64],
) -> NDArray[np.bool_]:
    """Which rows have the template's structure bytes and decimal stamp digits.

    Parameters
    ----------
    buf : ndarray of uint8
        The chunk's bytes.
    starts : ndarray (N,) of int64
        Byte offset of each message in ``buf``.
    length : int
        Message length L [bytes].
    word_offs, word_mask, word_ref : ndarray
        8-byte words of a message (byte offsets) covering its structure bytes; a message
        matches when ``word & mask == ref`` for each (little-endian words).
    digit_offs : ndarray of int64
        Byte offsets in a message that must hold ASCII '0'..'9' (stamp labels).

    Returns
    -------
    ndarray (N,) of bool
    """
    _check(buf.shape[0], starts, length, word_offs, 8)
    _check(buf.shape[0], starts, length, digit_offs, 1)
    n = starts.shape[0]
    ok = np.empty(n, dtype=np.bool_)
    for i in range(n):
        base = np.uint64(starts[i])
        diff = np.uint64(0)
        for j in range(word_offs.shape[0]):
            word = _u64(buf, base + np.uint64(word_offs[j]))
            diff |= (word & word_mask[j]) ^ word_ref[j]
        good = diff == 0
        if good:
            for d in range(digit_offs.shape[0]):
                c = buf[base + np.uint64(digit_offs[d])]
                if c < 48 or c > 57:
                    good = False
                    break
        ok[i] = good
    return ok


@njit_nogil
def gather_f8(
    buf: NDArray[np.uint8], starts: NDArray[np.int64], length: int, offs: NDArray[np.int64]
) -> NDArray[np.uint64]:
    """The 8-byte words at ``offs`` of every message -> (N, K) uint64 (the caller views them
    as '<f8')."""
    _check(buf.shape[0], starts, length, offs, 8)
    n, k = starts.shape[0], offs.shape[0]
    out = np.empty((n, k), dtype=np.uint64)
    for i in range(n):
        base = np.uint64(starts[i])
        for j in range(k):
            out[i, j] = _u64(buf, base + np.uint64(offs[j]))
    return out


@njit_nogil
def gather_int32(
    buf: NDArray[np.uint8],
    starts: NDArray[np.int64],
    length: int,
    offs: NDArray[np.int64],
    signed: bool,
) -> NDArray[np.int64]:
    """The little-endian 32-bit integers at ``offs`` of every message -> (N, K) int64
    (``signed``: int32, else uint32)."""
    _check(buf.shape[0], starts, length, offs, 4)
    n, k = starts.shape[0], offs.shape[0]
    out = np.empty((n, k), dtype=np.int64)
    for i in range(n):
        base = np.uint64(starts[i])
        for j in range(k):
            p = base + np.uint64(offs[j])
            v = (
                np.int64(buf[p])
                | (np.int64(buf[p + np.uint64(1)]) << 8)
                | (np.int64(buf[p + np.uint64(2)]) << 16)
                | (np.int64(buf[p + np.uint64(3)]) << 24)
            )
            if signed and v >= 2147483648:
                v -= 4294967296
            out[i, j] = v
    return out


@njit_nogil
def digits_value(
    buf: NDArray[np.uint8], starts: NDArray[np.int64], length: int, off: int, width: int
) -> NDArray[np.int64]:
    """The decimal number written by the ``width`` ASCII digits at ``off`` of every message
    (the caller has checked they are digits, :func:`rows_match`) -> (N,) int64."""
    if width < 0:
        raise IndexError("negative digit count")
    _check(buf.shape[0], starts, length, np.array([off], dtype=np.int64), width)
    n = starts.shape[0]
    out = np.empty(n, dtype=np.int64)
    for i in range(n):
        p = np.uint64(starts[i] + off)
        v = np.int64(0)
        for w in range(width):
            v = v * 10 + (np.int64(buf[p + np.uint64(w)]) - 48)
        out[i] = v
    return out
