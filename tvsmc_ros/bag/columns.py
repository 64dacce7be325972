"""Column-wise CDR decoding of the experiment topics, chunk by chunk, into numpy arrays.

Idea: messages of one topic that share their *structure* -- the same length, the same strings
(frame_id, joint names, layout labels) and the same sequence counts -- have every value at the
same byte offset. For each chunk, the messages of a topic are grouped by length; the first
message of a group is decoded by the small per-message CDR decoder below, which also records a
:class:`Template` (which byte ranges are structure, where the values sit). Every message of the
group whose structure bytes equal the template's is then decoded at once with strided
``np.frombuffer``-style gathers. Messages that differ get their own template (a few rounds) and
the rest are decoded one by one. Alignment (XCDR1, plain CDR) is relative to the byte after the
4-byte encapsulation header; little- and big-endian payloads are both read.

Checks and value reads of a layout are one gather each of typed values (unaligned views at
byte offsets of every message, zero-copy strided when the messages are evenly spaced): the
structure bytes as masked 8-byte words, the stamp digits, the integers, the float runs.

Types: sensor_msgs/msg/JointState, std_msgs/msg/Float64MultiArray (layout dim labels kept; a
``stamp=<sec>.<nanosec>`` label becomes the time stamp, its digits decoded column-wise),
trajectory_msgs/msg/JointTrajectory (preview windows) and rosgraph_msgs/msg/Clock.

Large bags are read by forked worker processes (decompression and decoding of batches of
chunks), their rows handed to the collectors in bag order by the calling process, so serial and
parallel reading give identical columns (see :func:`read_columns`). The rows' arrays come back
through shared slabs, not the pool's pipe (:mod:`tvsmc_ros.bag.slabs`).
Memory: per process one batch of decompressed chunks (a few in flight on the parallel path)
plus the columns kept, which are preallocated from the topics' message counts.
"""

from __future__ import annotations

import functools
import multiprocessing
import os
import re
import threading
from collections import deque
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import Future, ProcessPoolExecutor, ThreadPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from typing import Any, Literal, Protocol

import numpy as np
from numpy.typing import NDArray

from tvsmc_ros.bag.memory import no_hugepage_advice, prefault, prefault_later
from tvsmc_ros.bag.reader import Bag, BagError, ChunkData, MessageSpans, row_view
from tvsmc_ros.bag.slabs import Slabs

__all__ = [
    "JOINT_STATE",
    "MULTI_ARRAY",
    "TRAJECTORY",
    "CLOCK",
    "ClockColumns",
    "JointStateColumns",
    "MultiArrayColumns",
    "Template",
    "TrajectoryColumns",
    "decode_message",
    "read_columns",
]

JOINT_STATE = "sensor_msgs/msg/JointState"
MULTI_ARRAY = "std_msgs/msg/Float64MultiArray"
TRAJECTORY = "trajectory_msgs/msg/JointTrajectory"
CLOCK = "rosgraph_msgs/msg/Clock"
NS = 1_000_000_000
_STAMP_LABEL = re.compile(r"^stamp=(\d+)\.(\d{9})$")
_TEMPLATE_ROUNDS = 8
BATCH_BYTES = 1 << 20
"""Decompressed chunks smaller than this are merged into batches of about this many bytes
(amortises the fixed cost per decoding pass); larger chunks are decoded on their own, where
evenly spaced messages are read through zero-copy strided views."""

Meta = tuple[object, ...]
Item = tuple[object, ...]
"""Rows prepared by a collector from one decoded layout, to be checked and kept by ``add``."""
Arrays = dict[str, NDArray[Any]]
Selection = slice | NDArray[np.intp] | None
"""Columns of Float64MultiArray ``data`` to keep: a slice, an index array, or None for all."""


@dataclass
class Template:
    """Byte layout of one message, shared by every message with the same structure.

    Attributes
    ----------
    length : int
        Message length [bytes].
    little : bool
        Little-endian payload.
    struct : list of (int, int)
        Byte ranges ``[a, b)`` that must be equal in every message of the layout.
    ints : dict
        Name -> (offset, dtype code) of 32-bit integer values (``"i4"``/``"u4"``).
    floats : dict
        Name -> (offset, count) of float64 runs.
    digits : dict
        Name -> (offset, width) of ASCII decimal digit runs inside strings.
    meta : tuple
        The structure in decoded form (names, labels, counts): equal for equal structure.
    values : dict
        The decoded values of the message the template was built from (arrays of one row).
    """

    length: int
    little: bool
    struct: list[tuple[int, int]] = field(default_factory=list)
    ints: dict[str, tuple[int, str]] = field(default_factory=dict)
    floats: dict[str, tuple[int, int]] = field(default_factory=dict)
    digits: dict[str, tuple[int, int]] = field(default_factory=dict)
    meta: Meta = ()
    values: Arrays = field(default_factory=dict)


class _Cdr:
    """Per-message CDR decoder that records the :class:`Template` while it reads."""

    def __init__(self, data: bytes, where: str) -> None:
        if len(data) < 4:
            raise BagError(f"{where}: message of {len(data)} bytes has no CDR header")
        if data[0] != 0 or data[1] not in (0, 1):
            raise BagError(f"{where}: unsupported CDR encapsulation {data[:2].hex()}")
        self.data = data
        self.where = where
        self.pos = 4
        little = data[1] == 1
        self.end = "<" if little else ">"
        self.t = Template(len(data), little, struct=[(0, 4)])

    def _need(self, n: int) -> None:
        if n < 0 or self.pos + n > len(self.data):
            raise BagError(f"{self.where}: message is truncated or corrupt at byte {self.pos}")

    def align(self, n: int) -> None:
        self.pos += (-(self.pos - 4)) % n

    def count(self) -> int:
        """A sequence count or string length (structure)."""
        self.align(4)
        self._need(4)
        value = int(np.frombuffer(self.data, self.end + "u4", 1, self.pos)[0])
        self.t.struct.append((self.pos, self.pos + 4))
        self.pos += 4
        return value

    def int32(self, name: str, code: str) -> int:
        self.align(4)
        self._need(4)
        value = int(np.frombuffer(self.data, self.end + code, 1, self.pos)[0])
        self.t.ints[name] = (self.pos, code)
        self.t.values[name] = np.array([value], dtype=np.int64)
        self.pos += 4
        return value

    def string(self, digits_name: str | None = None) -> str:
        n = self.count()
        self._need(n)
        start = self.pos
        raw = self.data[start : start + n]
        self.pos += n
        if n and raw[-1] != 0:
            raise BagError(f"{self.where}: string at byte {start} is not NUL-terminated")
        try:
            text = raw[:-1].decode("utf-8") if n else ""
        except UnicodeDecodeError as exc:
            raise BagError(f"{self.where}: string at byte {start} is not UTF-8") from exc
        m = _STAMP_LABEL.match(text) if digits_name else None
        if m is None:
            self.t.struct.append((start, start + n))
            return text
        sec_at, nsec_at = start + m.start(1), start + m.start(2)
        self.t.struct.append((start, sec_at))
        self.t.struct.append((nsec_at - 1, nsec_at))
        self.t.struct.append((nsec_at + 9, start + n))
        self.t.digits[f"{digits_name}.sec"] = (sec_at, nsec_at - 1 - sec_at)
        self.t.digits[f"{digits_name}.nsec"] = (nsec_at, 9)
        self.t.values[f"{digits_name}.sec"] = np.array([int(m.group(1))], dtype=np.int64)
        self.t.values[f"{digits_name}.nsec"] = np.array([int(m.group(2))], dtype=np.int64)
        return text

    def floats(self, name: str) -> int:
        n = self.count()
        if n:
            self.align(8)
        self._need(8 * n)
        self.t.floats[name] = (self.pos, n)
        self.t.values[name] = np.frombuffer(self.data, self.end + "f8", n, self.pos)[None, :]
        self.pos += 8 * n
        return n

    def stamp(self, name: str = "stamp") -> None:
        self.int32(f"{name}.sec", "i4")
        self.int32(f"{name}.nsec", "u4")

    def done(self, meta: Meta) -> Template:
        if self.pos > len(self.data):
            raise BagError(f"{self.where}: message is truncated")
        self.t.meta = meta
        return self.t


def _decode_joint_state(c: _Cdr) -> Meta:
    c.stamp()
    c.string()  # frame_id (structure, ignored)
    names = tuple(c.string() for _ in range(c.count()))
    counts = tuple(c.floats(f) for f in ("position", "velocity", "effort"))
    return (names, counts)


def _decode_multi_array(c: _Cdr) -> Meta:
    dims = []
    for i in range(c.count()):
        label = c.string(digits_name=f"label{i}")
        size = c.count()
        stride = c.count()
        dims.append((label, size, stride, f"label{i}.sec" in c.t.digits))
    c.count()  # data_offset (structure)
    n = c.floats("data")
    return (tuple(dims), n)


def _decode_trajectory(c: _Cdr) -> Meta:
    c.stamp()
    c.string()
    names = tuple(c.string() for _ in range(c.count()))
    shape = []
    for i in range(c.count()):
        counts = tuple(
            c.floats(f"{i}.{f}") for f in ("positions", "velocities", "accelerations", "effort")
        )
        c.stamp(f"{i}.tfs")
        shape.append(counts)
    return (names, tuple(shape))


def _decode_clock(c: _Cdr) -> Meta:
    c.stamp()
    return ()


_DECODERS: dict[str, Callable[[_Cdr], Meta]] = {
    JOINT_STATE: _decode_joint_state,
    MULTI_ARRAY: _decode_multi_array,
    TRAJECTORY: _decode_trajectory,
    CLOCK: _decode_clock,
}


def decode_message(msg_type: str, data: bytes, where: str = "message") -> Template:
    """Decode one CDR message of a supported type (per-message path).

    Parameters
    ----------
    msg_type : str
        One of ``JOINT_STATE``, ``MULTI_ARRAY``, ``TRAJECTORY``, ``CLOCK``.
    data : bytes
        Serialized message, encapsulation header included.
    where : str
        Context for error messages.

    Returns
    -------
    Template
        Its layout; ``meta`` holds the structure (names, labels, counts) and ``values`` the
        values, each an array with one leading row.

    Raises
    ------
    BagError
        On a truncated or corrupt message or an unsupported type.
    """
    decoder = _DECODERS.get(msg_type)
    if decoder is None:
        raise BagError(f"{where}: no decoder for type {msg_type}")
    c = _Cdr(bytes(data), where)
    return c.done(decoder(c))


def _merge(ranges: Sequence[tuple[int, int]]) -> list[tuple[int, int]]:
    out: list[tuple[int, int]] = []
    for a, b in sorted(r for r in ranges if r[1] > r[0]):
        if out and a <= out[-1][1]:
            out[-1] = (out[-1][0], max(out[-1][1], b))
        else:
            out.append((a, b))
    return out


@dataclass
class _Plan:
    """A template compiled for whole-row decoding (cached per topic and message length).

    Every check and every value read is one gather of typed values (unaligned, at byte offsets
    of the row) into a contiguous block, so the cost per message does not grow with the number
    of structure ranges or value runs of the layout.
    """

    t: Template
    raw: NDArray[np.uint8]
    struct_idx: NDArray[np.int64]
    select: dict[str, NDArray[np.intp]]
    word_code: str
    word_offs: NDArray[np.int64]
    word_mask: NDArray[np.uint64] | NDArray[np.uint8]
    word_ref: NDArray[np.uint64] | NDArray[np.uint8]
    digit_offs: NDArray[np.int64]
    digit_split: list[tuple[str, int, int]]
    float_offs: NDArray[np.int64]
    float_split: list[tuple[str, int, int]]
    int_cols: dict[str, tuple[list[tuple[str, int]], NDArray[np.int64]]]
    """Per int code: the (name, column) pairs handed over one by one, and the byte offsets
    of every column gathered (grouped point fields included)."""
    float_groups: list[tuple[str, int, int]] = field(default_factory=list)
    """``("*.<field>", a, b)``: the float runs ``"<i>.<field>"`` of every point i = 0..m-1
    (a trajectory's points) lie side by side, in point order, in ``[a, b)`` of the gathered
    block; ``_extract`` hands them over as one (N, b - a) block instead of m (session 14:
    the m views per batch cost more than the gathers for 200-point windows)."""
    int_groups: dict[str, list[tuple[str, int, int]]] = field(default_factory=dict)
    """Per int code, the same for the integer fields ``"<i>.<field>"`` (columns a..b-1)."""


def _byte_cols(offsets: Sequence[int], width: int) -> NDArray[np.int64]:
    off = np.asarray(offsets, dtype=np.int64)
    return (off[:, None] + np.arange(width, dtype=np.int64)).ravel()


def _cover_words(mask: NDArray[np.bool_], width: int) -> list[int]:
    """Offsets of ``width``-byte words (inside the row) covering every set byte of ``mask``."""
    length = mask.size
    offs: list[int] = []
    covered = 0
    for i in np.flatnonzero(mask).tolist():
        if i < covered:
            continue
        w = min(i, length - width)
        offs.append(w)
        covered = w + width
    return offs


def _compile(t: Template, raw: bytes, select: dict[str, NDArray[np.intp]] | None) -> _Plan:
    merged = _merge(t.struct)
    parts = [np.arange(a, b, dtype=np.int64) for a, b in merged]
    struct_idx = np.concatenate(parts) if parts else np.empty(0, np.int64)
    raw_u8 = np.frombuffer(raw, dtype=np.uint8)
    length = raw_u8.size
    # structure bytes compared as masked 8-byte words (bytes for messages under 8 bytes)
    width, code = (8, "<u8") if length >= 8 else (1, "u1")
    mask = np.zeros(length, dtype=bool)
    mask[struct_idx] = True
    word_offs = _cover_words(mask, width)
    byte_mask = np.where(mask, np.uint8(0xFF), np.uint8(0))
    cols = _byte_cols(word_offs, width)
    word_mask = byte_mask[cols].view(code)
    word_ref = (raw_u8[cols] & byte_mask[cols]).view(code)
    digit_offs: list[int] = []
    digit_split: list[tuple[str, int, int]] = []
    for name, (off, w) in t.digits.items():
        digit_split.append((name, len(digit_offs), len(digit_offs) + w))
        digit_offs.extend(range(off, off + w))
    float_offs: list[int] = []
    split: list[tuple[str, int, int]] = []
    for name in _point_major(t.floats):
        off, n = t.floats[name]
        idx = np.arange(n) if select is None or name not in select else select[name]
        first = len(float_offs)
        float_offs.extend(int(off + 8 * i) for i in np.asarray(idx).tolist())
        split.append((name, first, len(float_offs)))
    e = "<" if t.little else ">"
    ints: dict[str, tuple[list[str], list[int]]] = {}
    for name in _point_major(t.ints):
        off, icode = t.ints[name]
        names, offs = ints.setdefault(e + icode, ([], []))
        names.append(name)
        offs.append(off)
    float_groups = _groups(split)
    int_groups = {k: _groups(_columns(v[0])) for k, v in ints.items()}
    return _Plan(
        t=t,
        raw=raw_u8,
        struct_idx=struct_idx,
        select=dict(select or {}),
        word_code=code,
        word_offs=np.asarray(word_offs, dtype=np.int64),
        word_mask=word_mask,
        word_ref=word_ref,
        digit_offs=np.asarray(digit_offs, dtype=np.int64),
        digit_split=digit_split,
        float_offs=np.asarray(float_offs, dtype=np.int64),
        float_split=_ungrouped(split, float_groups),
        int_cols={
            k: (
                [(n, a) for n, a, _b in _ungrouped(_columns(v[0]), int_groups[k])],
                np.asarray(v[1], dtype=np.int64),
            )
            for k, v in ints.items()
        },
        float_groups=float_groups,
        int_groups=int_groups,
    )


def _point_of(name: str) -> tuple[int, str] | None:
    """``"12.positions"`` -> (12, "positions"); None for a name that is not a point field."""
    head, dot, rest = name.partition(".")
    return (int(head), rest) if dot and head.isdigit() else None


def _point_major(fields: dict[str, Any]) -> list[str]:
    """The field names, point fields regrouped field by field (in point order within a
    field), after the other names in their own order."""
    plain = [n for n in fields if _point_of(n) is None]
    points = [(pt[1], pt[0], n) for n in fields if (pt := _point_of(n)) is not None]
    return plain + [n for _f, _i, n in sorted(points)]


def _columns(names: list[str]) -> list[tuple[str, int, int]]:
    """``(name, i, i + 1)`` for the i-th integer column."""
    return [(n, i, i + 1) for i, n in enumerate(names)]


def _ungrouped(
    split: list[tuple[str, int, int]], groups: list[tuple[str, int, int]]
) -> list[tuple[str, int, int]]:
    """The entries of ``split`` whose field no group of ``groups`` covers."""
    grouped = {g[2:] for g, _a, _b in groups}
    return [(n, a, b) for n, a, b in split if (pt := _point_of(n)) is None or pt[1] not in grouped]


def _groups(split: list[tuple[str, int, int]]) -> list[tuple[str, int, int]]:
    """``("*.<field>", a, b)`` for every point field whose runs ``0..m-1`` are consecutive in
    point order and of one width (what :func:`_point_major` lays out when the points agree)."""
    runs: dict[str, list[tuple[int, int, int]]] = {}
    for name, a, b in split:
        pt = _point_of(name)
        if pt is not None:
            runs.setdefault(pt[1], []).append((pt[0], a, b))
    out = []
    for f, r in runs.items():
        widths = {b - a for _i, a, b in r}
        points = [i for i, _a, _b in r]
        ends = [(a, b) for _i, a, b in r]
        adjacent = all(ends[k][1] == ends[k + 1][0] for k in range(len(ends) - 1))
        if len(widths) == 1 and points == list(range(len(r))) and adjacent:
            out.append((f"*.{f}", r[0][1], r[-1][2]))
    return out


class _Rows2D:
    """N messages of one length L in a byte buffer: row i is ``buf[offset + i*step :][:L]``.

    Evenly spaced messages (a regular recording) are a zero-copy strided view of the chunk;
    others are first gathered into a contiguous copy (``step = L``). Bounds are the caller's
    check (the spans lie inside the buffer); the ``np.ndarray`` constructor re-checks them.
    """

    __slots__ = ("buf", "offset", "step", "n", "length")

    def __init__(self, buf: NDArray[np.uint8], offset: int, step: int, n: int, length: int) -> None:
        self.buf = buf
        self.offset = offset
        self.step = step
        self.n = n
        self.length = length

    @classmethod
    def of(cls, buf: NDArray[np.uint8], starts: NDArray[np.int64], length: int) -> _Rows2D:
        """The messages of ``length`` bytes at ``starts`` of ``buf``."""
        n = starts.size
        if n == 0:
            return cls(np.zeros(length, np.uint8), 0, length, 0, length)
        step = int(starts[1] - starts[0]) if n > 1 else length
        if step >= length and (n < 3 or bool(np.all(np.diff(starts) == step))):
            return cls(buf, int(starts[0]), step, n, length)
        rows = row_view(buf, starts, length)
        return cls(np.ascontiguousarray(rows).reshape(-1), 0, length, n, length)

    def row(self, i: int) -> NDArray[np.uint8]:
        """Bytes of message ``i``."""
        a = self.offset + i * self.step
        return self.buf[a : a + self.length]

    def take(self, keep: NDArray[np.bool_]) -> _Rows2D:
        """The rows where ``keep`` is True (a contiguous copy)."""
        rows = self.at("u1", np.arange(self.length, dtype=np.int64))[keep]
        return _Rows2D(rows.reshape(-1), 0, self.length, rows.shape[0], self.length)

    def at(self, code: str, offsets: NDArray[np.int64]) -> NDArray[Any]:
        """Values of dtype ``code`` at byte ``offsets`` of every row -> contiguous (N, K).

        Every offset must satisfy ``0 <= offset <= L - itemsize`` (the plan's offsets do, by
        construction from a message of length L).
        """
        size = np.dtype(code).itemsize
        if self.n == 0 or offsets.size == 0:
            return np.empty((self.n, offsets.size), dtype=code)
        every = np.ndarray(
            (self.n, self.length - size + 1),
            dtype=code,
            buffer=self.buf,
            offset=self.offset,
            strides=(self.step, 1),
        )
        return every[:, offsets]


def _matching(plan: _Plan, rows: _Rows2D) -> tuple[NDArray[np.bool_], NDArray[np.uint8] | None]:
    """Rows whose structure bytes equal the plan's and whose stamp digits are decimal digits,
    and the rows' digit values (N, plan.digit_offs.size), valid in the matching rows (None
    when the layout has no stamp digits)."""
    # Each test is first made over the whole block (one flat reduction), and row by row only
    # when some row fails it: a regular recording has no such row, and numpy's reduction
    # along a short last axis costs 3-6x the flat one.
    words = rows.at(plan.word_code, plan.word_offs)
    np.bitwise_and(words, plan.word_mask, out=words)
    same = words == plan.word_ref
    ok = np.ones(rows.n, dtype=bool) if same.all() else same.all(axis=1)
    if not plan.digit_offs.size:
        return ok, None
    d = rows.at("u1", plan.digit_offs)
    np.subtract(d, np.uint8(48), out=d)  # '0'..'9' -> 0..9; any other byte wraps above 9
    digit = d <= 9
    if not digit.all():
        ok &= digit.all(axis=1)
    return ok, d


def _extract(plan: _Plan, rows: _Rows2D, digits: NDArray[np.uint8] | None) -> Arrays:
    """The value arrays of ``rows`` (all matching ``plan``); ``digits``: their digit values
    from :func:`_matching`."""
    t = plan.t
    e = "<" if t.little else ">"
    out: Arrays = {}
    for code, (names, offs) in plan.int_cols.items():
        block = rows.at(code, offs).astype(np.int64)
        groups = plan.int_groups.get(code, [])
        for group, a, b in groups:
            out[group] = block[:, a:b]
        for name, i in names:
            out[name] = block[:, i]
    floats = rows.at(e + "f8", plan.float_offs)
    if not t.little:
        floats = floats.astype(np.float64)
    for group, a, b in plan.float_groups:
        out[group] = floats[:, a:b]
    for name, a, b in plan.float_split:
        out[name] = floats[:, a:b]
    if plan.digit_split:
        assert digits is not None and digits.shape == (rows.n, plan.digit_offs.size)
        values = digits.astype(np.int64)
        for name, a, b in plan.digit_split:
            width = b - a
            out[name] = values[:, a:b] @ (10 ** np.arange(width - 1, -1, -1, dtype=np.int64))
    return out


class Sink(Protocol):
    """Receives decoded rows of one layout: structure, value arrays, log times [ns]."""

    def __call__(self, meta: Meta, arrays: Arrays, log_time: NDArray[np.int64]) -> None: ...

    def select(self, meta: Meta) -> dict[str, NDArray[np.intp]] | None:
        """Element indices of float fields to decode (None: all), from the structure."""
        ...


def decode_spans(
    msg_type: str,
    buf: NDArray[np.uint8],
    spans: MessageSpans,
    where: str,
    sink: Sink,
    cache: dict[int, object] | None = None,
) -> None:
    """Decode one topic's messages of a chunk column-wise; hand each layout's rows to ``sink``.

    ``sink(meta, arrays, log_time)`` receives the structure, the value arrays (one row per
    message; float fields narrowed by ``sink.select(meta)``) and the messages' log times [ns].
    ``cache`` (one per topic, kept across chunks) holds compiled layouts by message length.
    """
    plans: dict[int, object] = {} if cache is None else cache
    lengths = spans.length
    if lengths.size and lengths.min() == lengths.max():
        groups = [(int(lengths[0]), spans.start, spans.log_time)]
    else:
        groups = []
        for length in np.unique(lengths).tolist():
            sel = np.flatnonzero(lengths == length)
            groups.append((length, spans.start[sel], spans.log_time[sel]))
    for length, starts, log_t in groups:
        rows = _Rows2D.of(buf, starts, length)
        for _ in range(_TEMPLATE_ROUNDS):
            if rows.n == 0:
                break
            # The cached layout of this length, if row 0 has it (the check of every row tells);
            # else row 0's own layout, which row 0 matches by construction.
            plan = plans.get(length)
            found = _matching(plan, rows) if isinstance(plan, _Plan) else None
            if found is None or not found[0][0]:
                raw = rows.row(0).tobytes()
                t = decode_message(msg_type, raw, where)
                plan = _compile(t, raw, sink.select(t.meta))
                plans[length] = plan
                found = _matching(plan, rows)
            assert isinstance(plan, _Plan)
            ok, digits = found
            if ok.all():
                sink(plan.t.meta, _extract(plan, rows, digits), log_t)
                starts, log_t = starts[:0], log_t[:0]
                break
            ok[0] = True
            kept = None if digits is None else digits[ok]
            sink(plan.t.meta, _extract(plan, rows.take(ok), kept), log_t[ok])
            starts, log_t, rows = starts[~ok], log_t[~ok], rows.take(~ok)
        for a, lt in zip(starts.tolist(), log_t.tolist(), strict=True):
            t = decode_message(msg_type, buf[a : a + length].tobytes(), where)
            select = sink.select(t.meta)
            values = dict(t.values)
            for name, idx in (select or {}).items():
                values[name] = values[name][:, idx]
            sink(t.meta, values, np.array([lt], dtype=np.int64))


# ----------------------------------------------------------------------------------------------
# Column sets of each type
# ----------------------------------------------------------------------------------------------


def _stamp_ns(arrays: Arrays, name: str = "stamp") -> NDArray[np.int64]:
    ns: NDArray[np.int64] = arrays[f"{name}.sec"] * NS + arrays[f"{name}.nsec"]
    return ns


_I64_MAX = np.iinfo(np.int64).max
_ROWS_MAX_PREALLOC = 2 << 30
"""Largest column preallocated from a message count [bytes]; beyond, columns grow by doubling
(a count comes from the bag's summary, which a corrupt file may overstate). The reservation is
virtual: pages the rows never reach are never touched. 2 GiB holds the 1-hour bench bag's
largest column (all diagnostics values, 0.92 GB), which 512 MiB did not: its growth copied
0.5 GB, and a Fortran-ordered column a further 0.9 GB to trim (session 12). Where a machine
refuses the reservation, the column starts small and grows."""


_PREFAULT_MIN = 4 << 20
"""Columns smaller than this are not prefaulted [bytes]."""
_PREFAULT_AHEAD = 8 << 20
"""How far past the rows being written a column's pages are prefaulted, per lane [bytes]."""


class _Rows:
    """Columns filled in place, block by block: preallocated from the expected row count (the
    topic's message count) when known, else grown by doubling; no concatenation at the end,
    so the peak memory is about the kept columns."""

    def __init__(self, capacity: int = 0) -> None:
        self.capacity = max(int(capacity), 0)
        self.cols: dict[str, NDArray[Any]] = {}
        self.size: dict[str, int] = {}
        self.fortran: set[str] = set()
        """Keys kept in Fortran order (the memory layout earlier versions returned them in,
        which numerical results downstream can depend on in their last bits)."""
        self.ready: dict[str, int] = {}
        """Rows of each column whose pages are prefaulted or asked for (small columns: all)."""
        self.ahead: dict[str, int] = {}
        """Rows of each column that :data:`_PREFAULT_AHEAD` bytes per lane hold."""

    def add(self, **arrays: NDArray[Any]) -> None:
        for k, v in arrays.items():
            m = v.shape[0]
            n = self.size.get(k, 0)
            col = self.cols.get(k)
            if col is None:
                row_bytes = max(v.dtype.itemsize * int(np.prod(v.shape[1:], dtype=np.int64)), 1)
                cap = max(min(self.capacity, _ROWS_MAX_PREALLOC // row_bytes), m, 1024)
                order: Literal["C", "F"] = "F" if k in self.fortran else "C"
                try:
                    col = np.empty((cap, *v.shape[1:]), dtype=v.dtype, order=order)
                except MemoryError:  # a small machine refusing the reservation: grow instead
                    col = np.empty((max(m, 1024), *v.shape[1:]), dtype=v.dtype, order=order)
                self.cols[k] = col
            elif n + m > col.shape[0]:
                order = "F" if k in self.fortran else "C"
                shape = (max(2 * col.shape[0], n + m), *col.shape[1:])
                grown = np.empty(shape, dtype=col.dtype, order=order)
                grown[:n] = col[:n]
                self.cols[k] = col = grown
                self.ready.pop(k, None)  # (copied rows are written: no gain in prefaulting)
                self.ahead.pop(k, None)
            if n + m > self.ready.get(k, 0) - self.ahead.get(k, 0) // 2:
                self._prefault(k, col, n, n + m)
            col[n : n + m] = v
            self.size[k] = n + m

    def _prefault(self, key: str, col: NDArray[Any], n: int, end: int) -> None:
        """Have the page tables of ``col``'s next rows filled: up to ``end`` now (rows about to
        be written), and :data:`_PREFAULT_AHEAD` bytes per lane beyond on the background
        thread, one call per lane (:mod:`tvsmc_ros.bag.memory`); the writes then take no page
        faults. Small columns are skipped."""
        if col.nbytes < _PREFAULT_MIN:
            self.ready[key] = col.shape[0]
            return
        start = max(self.ready.get(key, 0), n)  # (rows before n are written already)
        if col.flags.c_contiguous:
            lanes, item = [col.ctypes.data], col.strides[0]
        else:  # Fortran order: one contiguous run of rows per trailing index
            item = col.itemsize
            lanes = [col.ctypes.data + j * col.shape[0] * item for j in range(col.size // len(col))]
        self.ahead[key] = _PREFAULT_AHEAD // item
        now = min(col.shape[0], max(end, start))
        stop = min(col.shape[0], max(now, end + self.ahead[key]))
        for base in lanes:
            if now > start and not prefault(base + start * item, (now - start) * item):
                stop = col.shape[0]  # refused: never ask again for this column
                break
            prefault_later(col, base + now * item, (stop - now) * item)
        self.ready[key] = stop

    def get(self, key: str, empty: NDArray[Any]) -> NDArray[Any]:
        """The rows of ``key`` (call once per key: the collector lets go of them)."""
        col = self.cols.pop(key, None)
        n = self.size.pop(key, 0)
        if col is None or n == 0:
            return empty
        if key in self.fortran and n != col.shape[0]:
            return np.asfortranarray(col[:n])
        return col[:n]


def _order(stamp: NDArray[np.int64], log_time: NDArray[np.int64]) -> NDArray[np.int64] | slice:
    """Indices sorting by stamp, keeping the first (by log time) of equal stamps; the slice
    ``[:]`` (no copy) when the stamps already increase strictly."""
    if stamp.size < 2 or bool(np.all(stamp[1:] > stamp[:-1])):
        return slice(None)
    idx = np.lexsort((log_time, stamp))
    keep = np.ones(idx.size, dtype=bool)
    keep[1:] = stamp[idx[1:]] != stamp[idx[:-1]]
    return idx[keep]


@dataclass(frozen=True)
class JointStateColumns:
    """JointState columns, sorted by stamp, duplicate stamps dropped (first kept).

    Attributes
    ----------
    names : tuple of str
        Joint names.
    stamp_ns : ndarray (N,) of int64
        header.stamp [ns].
    log_time : ndarray (N,) of int64
        Record log time [ns].
    position, velocity, effort : ndarray (N, n)
        [rad], [rad/s], [N m]; NaN where a message left the field empty. Stored joint-major
        (Fortran order) unless the rows had to be sorted; the values do not depend on it.
    """

    names: tuple[str, ...]
    stamp_ns: NDArray[np.int64]
    log_time: NDArray[np.int64]
    position: NDArray[np.float64]
    velocity: NDArray[np.float64]
    effort: NDArray[np.float64]


def _keep_names(sink: _JointStateSink | _TrajectorySink, names: tuple[str, ...]) -> None:
    """The first joint names a sink sees are its names; any other set later is an error."""
    if sink.names is None:
        sink.names = names
    elif names != sink.names:
        raise BagError(f"{sink.topic}: joint names changed from {sink.names} to {names}")


class _JointStateSink:
    def __init__(self, topic: str, capacity: int = 0) -> None:
        self.topic = topic
        self.names: tuple[str, ...] | None = None
        self.rows = _Rows(capacity)
        # Joint-major storage: the decoder's gathers come out joint-major, so each block is
        # a contiguous copy per joint (a row-major column takes a transposing copy, 3-6x the
        # time on 3.6 M rows). The values are the same; only the memory order differs.
        self.rows.fortran.update(("position", "velocity", "effort"))

    def select(self, meta: Meta) -> dict[str, NDArray[np.intp]] | None:
        """Decode every float field."""
        return None

    def __call__(self, meta: Meta, arrays: Arrays, log_time: NDArray[np.int64]) -> None:
        self.add(self.prepare(meta, arrays, log_time))

    def prepare(self, meta: Meta, arrays: Arrays, log_time: NDArray[np.int64]) -> Item:
        """The rows to add (no state used: runs in a worker process on the parallel path)."""
        names, counts = meta
        assert isinstance(names, tuple) and isinstance(counts, tuple)
        n, rows = len(names), log_time.size
        out: Arrays = {}
        for f, c in zip(("position", "velocity", "effort"), counts, strict=True):
            if c == n:
                out[f] = arrays[f]
            elif c == 0:
                out[f] = np.full((rows, n), np.nan)
            else:
                return (names, f"{self.topic}: {f} has {c} entries for {n} joints", {})
        out["stamp"] = _stamp_ns(arrays)
        out["log"] = log_time
        return (names, None, out)

    def add(self, item: Item) -> None:
        """Check the structure against the earlier rows and keep the rows."""
        names, error, out = item
        assert isinstance(names, tuple) and isinstance(out, dict)
        _keep_names(self, names)
        if error is not None:
            raise BagError(str(error))
        self.rows.add(**out)

    def finish(self) -> JointStateColumns:
        n = len(self.names or ())
        stamp = self.rows.get("stamp", np.empty(0, np.int64))
        log_t = self.rows.get("log", np.empty(0, np.int64))
        idx = _order(stamp, log_t)
        cols = [self.rows.get(f, np.empty((0, n)))[idx] for f in ("position", "velocity", "effort")]
        return JointStateColumns(self.names or (), stamp[idx], log_t[idx], *cols)


@dataclass(frozen=True)
class MultiArrayColumns:
    """Float64MultiArray columns (commands, diagnostics), sorted by stamp, duplicates dropped.

    Attributes
    ----------
    labels : tuple of str
        Layout dim labels other than the stamp label, in order.
    sizes : tuple of int
        Their sizes.
    stamp_ns : ndarray (N,) of int64
        Stamp from the ``stamp=`` label [ns] (the log time when a message has none).
    log_time : ndarray (N,) of int64
        Record log time [ns].
    data : ndarray (N, L) of float64
        ``data`` of each message (only the kept rows when the reader was given a selection).
    """

    labels: tuple[str, ...]
    sizes: tuple[int, ...]
    stamp_ns: NDArray[np.int64]
    log_time: NDArray[np.int64]
    data: NDArray[np.float64]


class _MultiArraySink:
    def __init__(
        self, topic: str, keep: Callable[[tuple[str, ...]], Selection], capacity: int = 0
    ) -> None:
        self.topic = topic
        self.keep = keep
        self.layout: tuple[tuple[str, ...], tuple[int, ...]] | None = None
        self.n_data: object = None
        self.rows = _Rows(capacity)

    def select(self, meta: Meta) -> dict[str, NDArray[np.intp]] | None:
        """The ``data`` elements that ``keep`` asks for, from the layout labels."""
        dims, n_data = meta
        assert isinstance(dims, tuple) and isinstance(n_data, int)
        sel = self.keep(tuple(d[0] for d in dims if not d[3]))
        return None if sel is None else {"data": np.arange(n_data)[sel]}

    def __call__(self, meta: Meta, arrays: Arrays, log_time: NDArray[np.int64]) -> None:
        self.add(self.prepare(meta, arrays, log_time))

    def prepare(self, meta: Meta, arrays: Arrays, log_time: NDArray[np.int64]) -> Item:
        """The rows to add (no state used: runs in a worker process on the parallel path)."""
        dims, n_data = meta
        assert isinstance(dims, tuple)
        labels = tuple(d[0] for d in dims if not d[3])
        sizes = tuple(d[1] for d in dims if not d[3])
        stamp_i = next((i for i, d in enumerate(dims) if d[3]), None)
        if stamp_i is None:
            stamp = log_time
        else:
            stamp = arrays[f"label{stamp_i}.sec"] * NS + arrays[f"label{stamp_i}.nsec"]
        return (labels, sizes, n_data, stamp, log_time, arrays["data"])

    def add(self, item: Item) -> None:
        """Check the layout against the earlier rows and keep the rows."""
        labels, sizes, n_data, stamp, log_time, data = item
        assert isinstance(stamp, np.ndarray) and isinstance(data, np.ndarray)
        assert isinstance(labels, tuple) and isinstance(sizes, tuple)
        assert isinstance(log_time, np.ndarray)
        if self.layout is None:
            self.layout = (labels, sizes)
            self.n_data = n_data
            if self.keep(labels) is not None:  # selected columns: Fortran order, as before
                self.rows.fortran.add("data")
        elif self.layout != (labels, sizes):
            raise BagError(f"{self.topic}: layout changed from {self.layout[0]} to {labels}")
        elif n_data != self.n_data:
            raise BagError(f"{self.topic}: data length changed from {self.n_data} to {n_data}")
        self.rows.add(stamp=stamp, log=log_time, data=data)

    def finish(self) -> MultiArrayColumns:
        labels, sizes = self.layout or ((), ())
        stamp = self.rows.get("stamp", np.empty(0, np.int64))
        log_t = self.rows.get("log", np.empty(0, np.int64))
        idx = _order(stamp, log_t)
        data = self.rows.get("data", np.empty((0, 0)))[idx]
        return MultiArrayColumns(labels, sizes, stamp[idx], log_t[idx], data)


@dataclass(frozen=True)
class TrajectoryColumns:
    """Reference preview points that govern each instant, sorted by stamp.

    Every window keeps only its points earlier than the next window's ``header.stamp`` (the
    newer window supersedes the rest); the last window keeps all its points. So the latest
    point at or before an instant belongs to the latest window that had started.

    Attributes
    ----------
    names : tuple of str
        Joint names.
    stamp_ns : ndarray (P,) of int64
        Absolute point times, header.stamp + time_from_start [ns].
    positions, velocities, accelerations : ndarray (P, n)
        q_d [rad], q̇_d [rad/s], q̈_d [rad/s²] (NaN where a point left the field empty).
    window_stamp_ns : ndarray (W,) of int64
        header.stamp of every window [ns].
    """

    names: tuple[str, ...]
    stamp_ns: NDArray[np.int64]
    positions: NDArray[np.float64]
    velocities: NDArray[np.float64]
    accelerations: NDArray[np.float64]
    window_stamp_ns: NDArray[np.int64]


@functools.lru_cache(maxsize=64)
def _filled(shape: tuple[tuple[int, ...], ...], n: int) -> tuple[bool, bool, bool]:
    """Whether every point of a window of this ``shape`` has ``n`` positions, velocities,
    accelerations (cached: a 200-point window's test costs 15 µs, and a layout repeats)."""
    p, v, a = (all(counts[k] == n for counts in shape) for k in range(3))
    return p, v, a


def _take_points(values: NDArray[np.float64], idx: NDArray[np.intp]) -> NDArray[np.float64]:
    """Points ``idx`` (flat, row-major over windows x points) of (W, m, n) window values ->
    (len(idx), n): what a boolean (W, m) mask selects, as one ``np.take`` along the points
    (a 2-D boolean mask on the 3-D block costs 10-20x as much)."""
    return np.take(values.reshape(-1, values.shape[-1]), idx, axis=0)


_WindowRows = tuple[
    NDArray[Any], NDArray[Any], NDArray[Any], NDArray[Any], NDArray[Any], NDArray[Any]
]
"""Windows awaiting their trim: header stamps, log times, point stamps (W, m) and the points'
positions, velocities and accelerations (W, m, n)."""


class _TrajectorySink:
    """Collects windows as (header stamp, point stamps, p, v, a); trims on finish per batch."""

    def __init__(self, topic: str) -> None:
        self.topic = topic
        self.names: tuple[str, ...] | None = None
        self.pending: list[_WindowRows] = []
        self.kept = _Rows()
        self.windows: list[NDArray[np.int64]] = []

    def select(self, meta: Meta) -> dict[str, NDArray[np.intp]] | None:
        """Decode every float field."""
        return None

    def __call__(self, meta: Meta, arrays: Arrays, log_time: NDArray[np.int64]) -> None:
        self.add(self.prepare(meta, arrays, log_time))

    def prepare(self, meta: Meta, arrays: Arrays, log_time: NDArray[np.int64]) -> Item:
        """The window rows to add (no state used: runs in a worker on the parallel path)."""
        names, shape = meta
        assert isinstance(names, tuple) and isinstance(shape, tuple)
        n, rows, m = len(names), log_time.size, len(shape)
        head = _stamp_ns(arrays)
        fields = []
        filled = _filled(shape, n)
        for k, f in enumerate(("positions", "velocities", "accelerations")):
            if m and n and filled[k]:  # every point filled
                # the points' (rows, m n) block as the reader grouped it, else one concatenate
                # of the m (rows, n) blocks (cheaper than np.stack's m expands)
                block = arrays.get(f"*.{f}")
                if block is None:
                    block = np.concatenate([arrays[f"{i}.{f}"] for i in range(m)], axis=1)
                fields.append(block.reshape(rows, m, n))
                continue
            block = np.full((rows, m, n), np.nan)
            for i, counts in enumerate(shape):
                if counts[k] == n:
                    if n:  # (n = 0: nothing to copy, and the reader may have grouped the runs)
                        block[:, i, :] = arrays[f"{i}.{f}"]
                elif counts[k] != 0:
                    return (names, f"{self.topic}: point {i} {f} has {counts[k]} entries", ())
            fields.append(block)
        tfs = np.zeros((rows, m), dtype=np.int64)
        if m:
            sec, nsec = (
                arrays[g] if g in arrays else np.stack([arrays[f"{i}{g[1:]}"] for i in range(m)], 1)
                for g in ("*.tfs.sec", "*.tfs.nsec")
            )
            tfs[:] = sec * NS + nsec
        return (names, None, (head, log_time, head[:, None] + tfs, *fields))

    def add(self, item: Item) -> None:
        """Check the joint names against the earlier windows and keep the window rows."""
        names, error, window = item
        assert isinstance(names, tuple) and isinstance(window, tuple)
        _keep_names(self, names)
        if error is not None:
            raise BagError(str(error))
        self.pending.append(window)

    def flush(self, final: bool = False) -> None:
        """Trim the windows collected so far; the latest one waits for its successor."""
        if not self.pending:
            return
        m_max = max(p[2].shape[1] for p in self.pending)

        def pad(a: NDArray[Any], fill: float) -> NDArray[Any]:
            if a.ndim == 1 or a.shape[1] == m_max:
                return a
            width = [(0, 0), (0, m_max - a.shape[1])] + [(0, 0)] * (a.ndim - 2)
            return np.pad(a, width, constant_values=fill)

        def cat(k: int, fill: float) -> NDArray[Any]:
            parts = [pad(p[k], fill) for p in self.pending]
            return parts[0] if len(parts) == 1 else np.concatenate(parts)

        head, log_t = cat(0, 0), cat(1, 0)
        pts = cat(2, _I64_MAX)
        vals = [cat(k, np.nan) for k in (3, 4, 5)]
        if head.size > 1 and not np.all(np.diff(head) > 0):
            order = np.lexsort((-log_t, head))  # by stamp; equal stamps: latest record first
            keep = np.ones(order.size, dtype=bool)
            keep[1:] = head[order[1:]] != head[order[:-1]]
            order = order[keep]
            head, log_t, pts = head[order], log_t[order], pts[order]
            vals = [v[order] for v in vals]
        last = head.size - 1
        nxt = np.append(head[1:], _I64_MAX)
        mask = (pts < nxt[:, None]) & (pts != _I64_MAX)
        if not final:
            mask[last] = False
        idx = np.flatnonzero(mask)  # row-major: the order of ``pts[mask]``
        p, v, a = (_take_points(x, idx) for x in vals)
        self.kept.add(stamp=np.take(pts, idx), p=p, v=v, a=a)
        self.windows.append(head[:last] if not final else head)
        self.pending = []
        if not final:
            p_, v_, a_ = (x[last:] for x in vals)
            w = (head[last:], log_t[last:], pts[last:], p_, v_, a_)
            self.pending = [w]

    @staticmethod
    def pretrim(items: list[Item]) -> Item | None:
        """Worker side of :meth:`flush` for one batch: when its windows are error-free, of one
        point count and in strictly increasing stamp order, every window but the last trimmed
        by its successor (what ``flush`` would keep), the last one whole; else None."""
        if not items or any(error is not None for _n, error, _w in items):
            return None
        windows = [w for _n, _e, w in items]
        assert all(isinstance(w, tuple) for w in windows)
        m = windows[0][2].shape[1]  # type: ignore[index]
        if any(w[2].shape[1] != m for w in windows):  # type: ignore[index]
            return None
        cols = [
            np.concatenate([w[k] for w in windows])  # type: ignore[index]
            for k in range(6)
        ]
        head = cols[0]
        if head.size > 1 and not bool(np.all(np.diff(head) > 0)):
            return None
        pts = cols[2][:-1]
        idx = np.flatnonzero((pts < head[1:, None]) & (pts != _I64_MAX))  # row-major order
        kept = (np.take(pts, idx), *(_take_points(c[:-1], idx) for c in cols[3:]))
        last = tuple(c[-1:] for c in cols)
        return (tuple(n for n, _e, _w in items), head, kept, last)

    def can_take(self, trimmed: Item) -> bool:
        """Whether :meth:`take` gives what ``add`` + ``flush`` would: the window carried from
        the previous batch (if any) is earlier than the batch and of the same point count."""
        _names, head, _kept, last = trimmed
        assert isinstance(head, np.ndarray) and isinstance(last, tuple)
        if not self.pending:
            return True
        if len(self.pending) != 1:
            return False
        carry = self.pending[0]
        return (
            carry[0].size == 1
            and carry[2].shape[1] == last[2].shape[1]
            and bool(carry[0][-1] < head[0])
        )

    def take(self, trimmed: Item) -> None:
        """Add a batch pre-trimmed by :meth:`pretrim` and flush it (after :meth:`can_take`)."""
        names_list, head, kept, last = trimmed
        assert isinstance(names_list, tuple) and isinstance(head, np.ndarray)
        assert isinstance(kept, tuple) and isinstance(last, tuple)
        for names in names_list:
            assert isinstance(names, tuple)
            _keep_names(self, names)
        if self.pending:
            c_head, _c_log, c_pts, *c_vals = self.pending[0]
            idx = np.flatnonzero((c_pts < head[0]) & (c_pts != _I64_MAX))
            c_p, c_v, c_a = (_take_points(x, idx) for x in c_vals)
            self.kept.add(stamp=np.take(c_pts, idx), p=c_p, v=c_v, a=c_a)
            self.windows.append(c_head)
        self.kept.add(stamp=kept[0], p=kept[1], v=kept[2], a=kept[3])
        self.windows.append(head[:-1])
        self.pending = [last]

    def finish(self) -> TrajectoryColumns:
        self.flush(final=True)
        n = len(self.names or ())
        stamp = self.kept.get("stamp", np.empty(0, np.int64))
        order: NDArray[np.int64] | slice = slice(None)  # no copy when already increasing
        if stamp.size > 1 and not bool(np.all(stamp[1:] > stamp[:-1])):
            order = np.argsort(stamp, kind="stable")
            keep = np.ones(order.size, dtype=bool)
            keep[:-1] = stamp[order[1:]] != stamp[order[:-1]]  # equal stamps: the later wins
            order = order[keep]
        p, v, a = (self.kept.get(k, np.empty((0, n)))[order] for k in ("p", "v", "a"))
        windows = np.concatenate(self.windows) if self.windows else np.empty(0, np.int64)
        return TrajectoryColumns(self.names or (), stamp[order], p, v, a, np.sort(windows))


@dataclass(frozen=True)
class ClockColumns:
    """/clock samples sorted by time: ``stamp_ns`` and ``log_time`` [ns]."""

    stamp_ns: NDArray[np.int64]
    log_time: NDArray[np.int64]


class _ClockSink:
    def __init__(self, topic: str, capacity: int = 0) -> None:
        self.rows = _Rows(capacity)

    def select(self, meta: Meta) -> dict[str, NDArray[np.intp]] | None:
        """Decode every float field."""
        return None

    def __call__(self, meta: Meta, arrays: Arrays, log_time: NDArray[np.int64]) -> None:
        self.add(self.prepare(meta, arrays, log_time))

    def prepare(self, meta: Meta, arrays: Arrays, log_time: NDArray[np.int64]) -> Item:
        """The rows to add."""
        return (_stamp_ns(arrays), log_time)

    def add(self, item: Item) -> None:
        """Keep the rows."""
        stamp, log_time = item
        assert isinstance(stamp, np.ndarray) and isinstance(log_time, np.ndarray)
        self.rows.add(stamp=stamp, log=log_time)

    def finish(self) -> ClockColumns:
        stamp = self.rows.get("stamp", np.empty(0, np.int64))
        log_t = self.rows.get("log", np.empty(0, np.int64))
        idx = _order(stamp, log_t)
        return ClockColumns(stamp[idx], log_t[idx])


Columns = JointStateColumns | MultiArrayColumns | TrajectoryColumns | ClockColumns


def read_columns(
    bag: Bag,
    topics: dict[str, str],
    *,
    keep: dict[str, Callable[[tuple[str, ...]], Selection]] | None = None,
    workers: int | None = None,
) -> dict[str, Columns]:
    """Decode the given topics of a bag column-wise, in one pass over its chunks.

    Chunks are decompressed and decoded in batches (:data:`BATCH_BYTES`). On a large bag
    (at least :data:`PARALLEL_MIN_BYTES` of wanted chunks) and a machine with several CPUs,
    worker processes (``fork``) decompress and decode the batches while this process hands
    their rows, in bag order, to the same collectors as the serial path: the result is
    identical either way. Without ``fork`` or when a pool cannot be started (or breaks), the
    remaining batches are read serially.

    Parameters
    ----------
    bag : Bag
        Open bag.
    topics : dict of str to str
        Topic -> expected message type (one of the supported types). Topics absent from the bag
        are left out of the result; a present topic of another type is an error.
    keep : dict, optional
        For Float64MultiArray topics: a function of the layout labels returning the slice of
        ``data`` to keep (None keeps all), to bound memory on long recordings.
    workers : int, optional
        Worker processes; None takes ``$TVSMC_BAG_WORKERS`` when set, else the CPUs available
        to this process on a large bag (else serial); 0 or 1 reads serially.

    Returns
    -------
    dict of str to columns
        Topic -> :class:`JointStateColumns`, :class:`MultiArrayColumns`,
        :class:`TrajectoryColumns` or :class:`ClockColumns`.

    Raises
    ------
    BagError
        On a wrong type, corrupt data, or a structure change (joint names, layout labels).

    Notes
    -----
    numpy's huge-page advice is off while the columns are filled
    (:func:`tvsmc_ros.bag.memory.no_hugepage_advice`: the kernel's compaction on first touch
    took 1.4-1.9x the read time here); the values do not depend on it.
    """
    with no_hugepage_advice():
        return _read_columns(bag, topics, keep, workers)


def _read_columns(
    bag: Bag,
    topics: dict[str, str],
    keep: dict[str, Callable[[tuple[str, ...]], Selection]] | None,
    workers: int | None,
) -> dict[str, Columns]:
    present = bag.topics()
    sinks: dict[str, _AnySink] = {}
    for topic, msg_type in topics.items():
        if topic not in present:
            continue
        count = bag.require(topic, msg_type).count
        if msg_type == JOINT_STATE:
            sinks[topic] = _JointStateSink(topic, count)
        elif msg_type == MULTI_ARRAY:
            choose = (keep or {}).get(topic, lambda _labels: None)
            sinks[topic] = _MultiArraySink(topic, choose, count)
        elif msg_type == TRAJECTORY:
            sinks[topic] = _TrajectorySink(topic)
        elif msg_type == CLOCK:
            sinks[topic] = _ClockSink(topic, count)
        else:
            raise BagError(f"{topic}: no column decoder for {msg_type}")
    job = _Job(bag, dict(topics), sinks, _units(bag, list(sinks), BATCH_BYTES))
    caches: dict[str, dict[int, object]] = {topic: {} for topic in sinks}
    n_workers = _worker_count(workers, job)
    done = _run_parallel(job, n_workers) if n_workers > 1 else 0
    for chunk in _prefetched(bag, job.units[done:], list(sinks)):
        for topic, spans in chunk.spans.items():
            sink = sinks[topic]
            where = f"{chunk.where} {topic}"
            decode_spans(topics[topic], chunk.buf, spans, where, sink, caches[topic])
            if isinstance(sink, _TrajectorySink):
                sink.flush()
    return {topic: sink.finish() for topic, sink in sinks.items()}


# ----------------------------------------------------------------------------------------------
# Batches of chunks, serial and parallel reading
# ----------------------------------------------------------------------------------------------

_AnySink = _JointStateSink | _MultiArraySink | _TrajectorySink | _ClockSink
PARALLEL_MIN_BYTES = 48 << 20
"""Bags with fewer decompressed bytes of wanted chunks are read serially [bytes]."""
_AHEAD = 3
"""Batches in flight per worker (bounds the memory of the parallel path)."""

Unit = tuple[int, tuple[int, ...] | None, int]
"""(file number, chunk numbers or None for the file's messages outside chunks, bytes)."""
Calls = list[list[tuple[str, str, list[Item] | Item]]]
"""What a worker decoded from one unit: per chunk batch, per topic, the prepared rows
(``"items"``) or, for reference windows, the batch pre-trimmed (``"trimmed"``)."""


@dataclass
class _Job:
    bag: Bag
    topics: dict[str, str]
    sinks: dict[str, _AnySink]
    units: list[Unit]


def _units(bag: Bag, wanted: list[str], max_bytes: int) -> list[Unit]:
    """Consecutive chunks of each file grouped into batches of about ``max_bytes`` (amortises
    the fixed cost of each decoding pass over many small chunks), then the file's unchunked
    messages. The same units, in the same order, on the serial and the parallel path."""
    units: list[Unit] = []
    if not wanted:
        return units
    for fn in range(bag.file_count):
        group: list[int] = []
        size = 0
        for _fn, k, usize in bag.chunk_list(wanted, fn):
            group.append(k)
            size += usize
            if size >= max_bytes:
                units.append((fn, tuple(group), size))
                group, size = [], 0
        if group:
            units.append((fn, tuple(group), size))
        units.append((fn, None, 0))
    return units


def _load(bag: Bag, unit: Unit, wanted: list[str]) -> Iterator[ChunkData]:
    fn, chunk_nos, _size = unit
    if chunk_nos is None:
        yield from bag.unchunked(fn, wanted)
        return
    yield _merge_chunks([bag.read_chunk(fn, k, wanted) for k in chunk_nos])


PREFETCH = 2
"""Batches read and decompressed ahead of the decoding on the serial path (a thread)."""


def _prefetched(bag: Bag, units: Sequence[Unit], wanted: list[str]) -> Iterator[ChunkData]:
    """The chunks of ``units`` in order; a helper thread reads and decompresses up to
    :data:`PREFETCH` batches ahead while the caller decodes (zstd and the large numpy
    gathers release the GIL, so both run at once on two CPUs). The thread is the only reader
    of the file while this runs; an error surfaces here, in bag order."""
    if len(units) < 2:
        for unit in units:
            yield from _load(bag, unit, wanted)
        return
    with ThreadPoolExecutor(max_workers=1, thread_name_prefix="bag_prefetch") as pool:
        pending: deque[Future[list[ChunkData]]] = deque()
        try:
            for unit in units:
                pending.append(pool.submit(lambda u: list(_load(bag, u, wanted)), unit))
                if len(pending) > PREFETCH:
                    yield from pending.popleft().result()
            while pending:
                yield from pending.popleft().result()
        finally:
            for f in pending:
                f.cancel()


def _worker_count(workers: int | None, job: _Job) -> int:
    """Worker processes for the job: ``workers``, else ``$TVSMC_BAG_WORKERS``, else the CPUs
    available on a large bag; 0 (serial) when below 2, without ``fork``, or in a daemonic
    process (which may not have children)."""
    env = os.environ.get("TVSMC_BAG_WORKERS", "").strip()
    if workers is not None:
        n = workers
    elif env.isdigit():
        n = int(env)
    elif sum(u[2] for u in job.units) < PARALLEL_MIN_BYTES:
        return 0
    else:
        try:
            n = len(os.sched_getaffinity(0))
        except (AttributeError, OSError):
            n = os.cpu_count() or 1
    if n < 2 or "fork" not in multiprocessing.get_all_start_methods():
        return 0
    if multiprocessing.current_process().daemon:
        return 0
    return min(n, sum(1 for u in job.units if u[1] is not None))


class _Recorder:
    """A sink stand-in in a worker: prepares the rows with the real sink, keeps the items."""

    def __init__(self, sink: _AnySink) -> None:
        self.sink = sink
        self.items: list[Item] = []

    def select(self, meta: Meta) -> dict[str, NDArray[np.intp]] | None:
        """The real sink's choice of float fields."""
        return self.sink.select(meta)

    def __call__(self, meta: Meta, arrays: Arrays, log_time: NDArray[np.int64]) -> None:
        self.items.append(self.sink.prepare(meta, arrays, log_time))


_JOB: _Job | None = None
"""The job of the running pool, inherited by its forked workers."""
_SLABS: Slabs | None = None
"""The running pool's shared slabs (one per batch in flight), inherited by its workers."""
SLAB_MIN_BYTES = 4 << 20
SLAB_MAX_BYTES = 64 << 20
"""Bytes per slab: twice the largest batch, within these bounds (an array that does not fit
goes through the pipe instead, see :mod:`tvsmc_ros.bag.slabs`)."""
_POOL_LOCK = threading.Lock()
_WORKER: dict[str, object] = {}


def _work(i: int, slot: int) -> tuple[Calls, BagError | None] | None:
    """Worker: decode unit ``i`` of the inherited job into prepared rows per topic, and the
    error that stopped it (the parent adds the rows, then raises it: the serial order).
    None when a chunk had to be walked (it may declare channels: the parent then reads on
    serially from this unit). The rows' arrays travel in shared slab ``slot``."""
    job, slabs = _JOB, _SLABS
    assert job is not None and slabs is not None
    if _WORKER.get("pid") != os.getpid():
        job.bag.reopen()
        _WORKER.clear()
        _WORKER.update(pid=os.getpid(), caches={topic: {} for topic in job.sinks})
    caches = _WORKER["caches"]
    assert isinstance(caches, dict)
    out: Calls = []
    try:
        for chunk in _load(job.bag, job.units[i], list(job.sinks)):
            if chunk.walked:
                return None
            per: list[tuple[str, str, list[Item] | Item]] = []
            out.append(per)
            for topic, spans in chunk.spans.items():
                rec = _Recorder(job.sinks[topic])
                per.append((topic, "items", rec.items))
                where = f"{chunk.where} {topic}"
                decode_spans(job.topics[topic], chunk.buf, spans, where, rec, caches[topic])
                if isinstance(job.sinks[topic], _TrajectorySink):
                    trimmed = _TrajectorySink.pretrim(rec.items)
                    if trimmed is not None:
                        per[-1] = (topic, "trimmed", trimmed)
    except BagError as exc:
        return slabs.pack(slot, out), exc  # type: ignore[return-value]
    return slabs.pack(slot, out), None  # type: ignore[return-value]


def _unpack(job: _Job, slabs: Slabs, slot: int, calls: Calls) -> Calls:
    """A worker's rows with their arrays taken from slab ``slot``: views for the collectors
    that copy what they are given (the slab is free again once the rows are handed over),
    copies for the reference windows, which keep their latest window until the next batch."""
    out: Calls = []
    for per in calls:
        rows: list[tuple[str, str, list[Item] | Item]] = []
        for topic, kind, payload in per:
            keeps = isinstance(job.sinks[topic], _TrajectorySink)
            taken = slabs.unpack(slot, payload, copy=keeps)
            assert isinstance(taken, list | tuple)
            rows.append((topic, kind, taken))
        out.append(rows)
    return out


def _replay(job: _Job, calls: Calls) -> bool:
    """Hand a unit's rows to the sinks, as the serial path would; False (nothing handed) when
    a pre-trimmed batch does not follow on from the windows before it."""
    for per in calls:
        for topic, kind, payload in per:
            sink = job.sinks[topic]
            if kind == "trimmed":
                assert isinstance(sink, _TrajectorySink) and isinstance(payload, tuple)
                if not sink.can_take(payload):
                    return False
    for per in calls:
        for topic, kind, payload in per:
            sink = job.sinks[topic]
            if kind == "trimmed":
                assert isinstance(sink, _TrajectorySink) and isinstance(payload, tuple)
                sink.take(payload)
                continue
            assert isinstance(payload, list)
            for item in payload:
                sink.add(item)
            if isinstance(sink, _TrajectorySink):
                sink.flush()
    return True


def _run_parallel(job: _Job, n_workers: int) -> int:
    """Read the job's units with ``n_workers`` forked workers; the number of units done (the
    caller reads the rest serially: all of them when no pool could be started)."""
    global _JOB, _SLABS
    if not _POOL_LOCK.acquire(blocking=False):  # another thread's pool owns _JOB: serial
        return 0
    in_flight = _AHEAD * n_workers
    largest = max((u[2] for u in job.units), default=0)
    try:
        slabs = Slabs(in_flight, min(max(2 * largest, SLAB_MIN_BYTES), SLAB_MAX_BYTES))
        _JOB, _SLABS = job, slabs
        pool = ProcessPoolExecutor(n_workers, mp_context=multiprocessing.get_context("fork"))
    except (OSError, ValueError, ImportError, NotImplementedError):
        _JOB = _SLABS = None
        _POOL_LOCK.release()
        return 0
    pending: dict[int, tuple[Future[tuple[Calls, BagError | None] | None], int]] = {}
    free = list(range(in_flight))
    todo = iter([i for i, u in enumerate(job.units) if u[1] is not None])
    try:
        for i, unit in enumerate(job.units):
            try:
                while free:
                    k = next(todo, None)
                    if k is None:
                        break
                    slot = free.pop()
                    pending[k] = (pool.submit(_work, k, slot), slot)
                if unit[1] is None:  # messages outside chunks: read here, in order
                    for chunk in _load(job.bag, unit, list(job.sinks)):
                        _replay_chunk(job, chunk)
                    continue
                fut, slot = pending.pop(i)
                calls = fut.result()
            except (BrokenProcessPool, OSError):
                return i
            if calls is None:
                return i
            handed = _replay(job, _unpack(job, slabs, slot, calls[0]))
            free.append(slot)  # the collectors copied the views: the slab is free again
            if not handed:
                return i
            if calls[1] is not None:
                raise calls[1]
        return len(job.units)
    finally:
        for fut, _slot in pending.values():
            fut.cancel()
        pool.shutdown(wait=True, cancel_futures=True)
        _JOB = _SLABS = None
        _POOL_LOCK.release()


def _replay_chunk(job: _Job, chunk: ChunkData) -> None:
    for topic, spans in chunk.spans.items():
        sink = job.sinks[topic]
        decode_spans(job.topics[topic], chunk.buf, spans, f"{chunk.where} {topic}", sink, {})
        if isinstance(sink, _TrajectorySink):
            sink.flush()


def _merge_chunks(batch: list[ChunkData]) -> ChunkData:
    if len(batch) == 1:
        return batch[0]
    bases = np.cumsum([0] + [c.buf.size for c in batch[:-1]])
    spans: dict[str, MessageSpans] = {}
    for topic in dict.fromkeys(t for c in batch for t in c.spans):
        parts = [
            (c.spans[topic], int(b)) for c, b in zip(batch, bases, strict=True) if topic in c.spans
        ]
        spans[topic] = MessageSpans(
            np.concatenate([s.start + b for s, b in parts]),
            np.concatenate([s.length for s, _b in parts]),
            np.concatenate([s.log_time for s, _b in parts]),
            np.concatenate([s.publish_time for s, _b in parts]),
        )
    where = batch[0].where if batch[0].where == batch[-1].where else f"{batch[0].where}.."
    walked = any(c.walked for c in batch)
    return ChunkData(np.concatenate([c.buf for c in batch]), spans, where, walked)
