"""Minimal little-endian CDR (XCDR1, as rmw_fastrtps writes it) for the graph's hot messages.

Encoding/decoding JointState, Float64MultiArray and Clock through Python message objects costs
tens of µs per message in rclpy; on the 1 kHz lockstep path that is most of a step. These
helpers read and write the serialized bytes directly (``raw=True`` subscriptions, ``publish``
of ``bytes``). Layout rules: a 4-byte encapsulation header ``00 01 00 00``; every primitive is
aligned to its size relative to the end of that header; a string is a uint32 length (with the
terminating NUL) then the bytes and the NUL; a sequence is a uint32 count then the elements.
test/nodes/test_messages.py checks every encoder and decoder against rclpy's
``serialize_message``/``deserialize_message``.
"""

from __future__ import annotations

import struct
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from tvsmc_ros.core.config import ros_string_fault

FloatArray = NDArray[np.float64]
HEADER = b"\x00\x01\x00\x00"
_U32 = struct.Struct("<I")
_TIME = struct.Struct("<iI")


class CdrError(ValueError):
    """Bytes that are not a well-formed message of the expected layout."""


class Writer:
    """Appends CDR primitives to a buffer (offsets relative to the encapsulation header)."""

    __slots__ = ("buf",)

    def __init__(self) -> None:
        self.buf = bytearray(HEADER)

    def _align(self, n: int) -> None:
        pad = -(len(self.buf) - 4) % n
        if pad:
            self.buf += b"\x00" * pad

    def u8(self, value: int) -> None:
        """uint8 / byte (no alignment)."""
        self.buf += bytes((value,))

    def u32(self, value: int) -> None:
        """uint32 (also the sequence/string length prefix)."""
        self._align(4)
        self.buf += _U32.pack(value)

    def time(self, sec: int, nanosec: int) -> None:
        """builtin_interfaces/Time (int32 sec, uint32 nanosec)."""
        self._align(4)
        self.buf += _TIME.pack(sec, nanosec)

    def string(self, text: str) -> None:
        """A string with its length prefix and NUL.

        Raises
        ------
        CdrError
            When ``text`` is not a ROS string (:func:`~tvsmc_ros.core.config.ros_string_fault`):
            it holds a NUL (the terminator) or a character UTF-8 cannot encode (a lone
            surrogate, e.g. from a mis-decoded byte string).
        """
        fault = ros_string_fault(text)
        if fault is not None:
            raise CdrError(f"string {text!r} {fault}")
        raw = text.encode("utf-8")
        self.u32(len(raw) + 1)
        self.buf += raw + b"\x00"

    def doubles(self, values: FloatArray) -> None:
        """A sequence<float64>."""
        arr = np.ascontiguousarray(values, dtype="<f8")
        self.u32(arr.size)
        if arr.size:
            self._align(8)
            self.buf += arr.tobytes()

    def bytes(self) -> bytes:
        """The message bytes."""
        return bytes(self.buf)


class Reader:
    """Reads CDR primitives from message bytes; raises CdrError past the end."""

    __slots__ = ("data", "pos")

    def __init__(self, data: bytes) -> None:
        if len(data) < 4 or data[1] != 1:
            raise CdrError("not little-endian CDR")
        self.data = data
        self.pos = 4

    def _align(self, n: int) -> None:
        self.pos += -(self.pos - 4) % n

    def _need(self, n: int) -> None:
        if self.pos + n > len(self.data):
            raise CdrError("message is truncated")

    def u8(self) -> int:
        """uint8 / byte (no alignment)."""
        self._need(1)
        self.pos += 1
        return self.data[self.pos - 1]

    def u32(self) -> int:
        """uint32."""
        self._align(4)
        self._need(4)
        (v,) = _U32.unpack_from(self.data, self.pos)
        self.pos += 4
        return int(v)

    def time(self) -> tuple[int, int]:
        """(sec, nanosec)."""
        self._align(4)
        self._need(8)
        sec, nsec = _TIME.unpack_from(self.data, self.pos)
        self.pos += 8
        return int(sec), int(nsec)

    def string(self) -> str:
        """A string (length prefix, bytes, NUL)."""
        n = self.u32()
        if n == 0:
            return ""
        self._need(n)
        raw = self.data[self.pos : self.pos + n - 1]
        self.pos += n
        return raw.decode("utf-8")

    def strings(self) -> list[str]:
        """A sequence<string>."""
        return [self.string() for _ in range(self.u32())]

    def doubles(self) -> FloatArray:
        """A sequence<float64> (a copy)."""
        n = self.u32()
        if n == 0:
            return np.zeros(0)
        self._align(8)
        self._need(8 * n)
        out = np.frombuffer(self.data, dtype="<f8", count=n, offset=self.pos).astype(np.float64)
        self.pos += 8 * n
        return out


def encode_joint_state(
    sec: int,
    nanosec: int,
    names: Sequence[str],
    q: FloatArray,
    dq: FloatArray,
    effort: FloatArray,
    frame_id: str = "",
) -> bytes:
    """sensor_msgs/JointState bytes."""
    w = Writer()
    w.time(sec, nanosec)
    w.string(frame_id)
    w.u32(len(names))
    for name in names:
        w.string(name)
    w.doubles(q)
    w.doubles(dq)
    w.doubles(effort)
    return w.bytes()


def decode_joint_state(
    data: bytes,
) -> tuple[tuple[int, int], list[str], FloatArray, FloatArray, FloatArray]:
    """((sec, nanosec), names, position, velocity, effort) of JointState bytes."""
    r = Reader(data)
    stamp = r.time()
    r.string()
    names = r.strings()
    return stamp, names, r.doubles(), r.doubles(), r.doubles()


def encode_multiarray(
    dims: Sequence[tuple[str, int, int]], data: FloatArray, data_offset: int = 0
) -> bytes:
    """std_msgs/Float64MultiArray bytes: dims = (label, size, stride) each."""
    w = Writer()
    _write_dims(w, dims)
    w.u32(data_offset)
    w.doubles(data)
    return w.bytes()


def _write_dims(w: Writer, dims: Sequence[tuple[str, int, int]]) -> list[int]:
    """The MultiArrayLayout dims sequence; returns where each label's characters start."""
    w.u32(len(dims))
    label_at = []
    for label, size, stride in dims:
        w.string(label)
        label_at.append(len(w.buf) - len(label.encode("utf-8")) - 1)
        w.u32(size)
        w.u32(stride)
    return label_at


def decode_multiarray(data: bytes) -> tuple[list[tuple[str, int, int]], FloatArray]:
    """(dims, data) of Float64MultiArray bytes (data_offset ignored)."""
    r = Reader(data)
    dims = [(r.string(), r.u32(), r.u32()) for _ in range(r.u32())]
    r.u32()
    return dims, r.doubles()


def encode_clock(sec: int, nanosec: int) -> bytes:
    """rosgraph_msgs/Clock bytes."""
    return HEADER + _TIME.pack(sec, nanosec)


# --- fixed layouts: one struct call per message on the hot path ----------------------------------


def _pad(pos: int, n: int) -> int:
    """Padding bytes that align ``pos`` (relative to the header end) to ``n``."""
    return -pos % n


class FixedJointState:
    """JointState bytes for fixed joint ``names`` and an empty frame_id, in one ``pack``.

    :meth:`decode` takes the same layout in one ``unpack_from`` and returns None for any other
    layout (then use :func:`decode_joint_state`).
    """

    def __init__(self, names: Sequence[str]) -> None:
        n = len(names)
        w = Writer()
        w.string("")
        w.u32(n)
        for name in names:
            w.string(name)
        self.middle = bytes(w.buf[4:])  # frame_id + names, starting right after the stamp
        # Meaningful byte ranges of the middle (padding may hold anything on the wire).
        self._checks: list[tuple[int, int]] = []
        pos = 8  # relative to the header end, after the stamp
        for text in ["", *names]:
            pos += _pad(pos, 4)
            size = 4 + len(text.encode("utf-8")) + 1
            self._checks.append((4 + pos, 4 + pos + size))
            pos += size
            if not self._checks[1:] and text == "":
                pos += _pad(pos, 4)
                self._checks.append((4 + pos, 4 + pos + 4))  # the names count
                pos += 4
        pos = 8 + len(self.middle)
        fmt = f"<4siI{len(self.middle)}s"
        for _ in range(3):
            p4 = _pad(pos, 4)
            pos += p4 + 4
            p8 = _pad(pos, 8) if n else 0
            pos += p8 + 8 * n
            fmt += f"{p4}xI{p8}x{n}d"
        self.n = n
        self.struct = struct.Struct(fmt)
        self._body = struct.Struct(fmt[:1] + fmt[1 + len(f"4siI{len(self.middle)}s") :])
        self._offset = 12 + len(self.middle)

    def encode(
        self, sec: int, nanosec: int, q: FloatArray, dq: FloatArray, effort: FloatArray
    ) -> bytes:
        """The message bytes (stamp, q [rad], q̇ [rad/s], effort [N m])."""
        n = self.n
        return self.struct.pack(
            HEADER, sec, nanosec, self.middle, n, *q.tolist(), n, *dq.tolist(), n, *effort.tolist()
        )

    def decode(self, data: bytes) -> tuple[int, int, FloatArray, FloatArray, FloatArray] | None:
        """(sec, nanosec, q, q̇, effort) when ``data`` has exactly this layout, else None."""
        if len(data) != self.struct.size:
            return None
        for start, end in self._checks:
            if data[start:end] != self.middle[start - 12 : end - 12]:
                return None
        sec, nsec = _TIME.unpack_from(data, 4)
        vals = self._body.unpack_from(data, self._offset)
        n = self.n
        if vals[0] != n or vals[n + 1] != n or vals[2 * n + 2] != n:
            return None
        arr = np.array(vals, dtype=np.float64)
        return sec, nsec, arr[1 : n + 1], arr[n + 2 : 2 * n + 2], arr[2 * n + 3 :]


class FixedCommand:
    """Float64MultiArray command bytes ``[("joint", n, n), (stamp label, 1, 1)]``, per label
    length one cached struct (the label length changes only when sec gains a digit)."""

    def __init__(self, n: int) -> None:
        self.n = n
        self._cache: dict[int, struct.Struct] = {}

    def _struct(self, label_len: int) -> struct.Struct:
        st = self._cache.get(label_len)
        if st is None:
            pos = 4 + 4 + 6  # dims count, "joint" length, "joint\0"
            fmt = "<4sII6s"
            p = _pad(pos, 4)
            fmt += f"{p}xII"
            pos += p + 8
            fmt += f"I{label_len + 1}s"
            pos += 4 + label_len + 1
            p = _pad(pos, 4)
            fmt += f"{p}xIII"  # size, stride, data_offset
            pos += p + 12
            fmt += "I"
            pos += 4
            p = _pad(pos, 8) if self.n else 0
            fmt += f"{p}x{self.n}d"
            st = struct.Struct(fmt)
            self._cache[label_len] = st
        return st

    def encode(self, label: str, tau: FloatArray) -> bytes:
        """Bytes of the command ``tau`` [N m] carrying the layout label ``label``."""
        raw = label.encode("ascii")
        n = self.n
        return self._struct(len(raw)).pack(
            HEADER, 2, 6, b"joint\x00", n, n, len(raw) + 1, raw + b"\x00", 1, 1, 0, n, *tau.tolist()
        )

    def decode(self, data: bytes) -> tuple[str, FloatArray] | None:
        """(stamp label, data) when ``data`` has exactly this layout, else None."""
        if len(data) < 32:
            return None
        (label_len,) = _U32.unpack_from(data, 28)
        if not 1 <= label_len <= 64:
            return None
        st = self._struct(label_len - 1)
        if len(data) != st.size:
            return None
        v = st.unpack_from(data)
        n = self.n
        if v[1:6] != (2, 6, b"joint\x00", n, n) or v[8:12] != (1, 1, 0, n):
            return None
        label = v[7][:-1].decode("ascii", errors="replace")
        return label, np.array(v[12:], dtype=np.float64)


class MultiArrayTemplate:
    """Float64MultiArray bytes of a fixed layout in which one dim label changes per message
    (a ``stamp=`` label): the bytes are built once per label length, then each message is
    a copy with the label and the data written at their offsets (same bytes as
    :func:`encode_multiarray`)."""

    def __init__(self, dims: Sequence[tuple[str, int, int]], vary: int, n_data: int) -> None:
        self.dims = list(dims)
        self.vary = vary
        self.n_data = n_data
        self._cache: dict[int, tuple[bytes, int, int]] = {}

    def _template(self, label_len: int) -> tuple[bytes, int, int]:
        tpl = self._cache.get(label_len)
        if tpl is None:
            dims = list(self.dims)
            _, size, stride = dims[self.vary]
            dims[self.vary] = ("#" * label_len, size, stride)  # the slot, overwritten per message
            w = Writer()
            label_at = _write_dims(w, dims)[self.vary]
            w.u32(0)  # data_offset
            w.doubles(np.zeros(self.n_data))
            tpl = (w.bytes(), label_at, len(w.buf) - 8 * self.n_data)
            self._cache[label_len] = tpl
        return tpl

    def encode(self, label: str, data: FloatArray) -> bytes:
        """Bytes with dim ``vary`` labelled ``label`` (ASCII) and ``data`` (n_data values)."""
        raw = label.encode("ascii")
        values = np.ascontiguousarray(data, dtype="<f8").reshape(-1)
        if values.size != self.n_data:
            raise CdrError(f"{values.size} values for a layout of {self.n_data}")
        tpl, label_at, data_at = self._template(len(raw))
        buf = bytearray(tpl)
        buf[label_at : label_at + len(raw)] = raw
        buf[data_at:] = values.tobytes()
        return bytes(buf)


def _point_dtype(n: int) -> np.dtype:
    """One JointTrajectoryPoint of n joints (empty effort) starting 4 mod 8 past the header."""
    return np.dtype(
        {
            "names": ["np", "pos", "nv", "vel", "na", "acc", "ne", "sec", "nsec"],
            "formats": [
                "<u4",
                ("<f8", (n,)),
                "<u4",
                ("<f8", (n,)),
                "<u4",
                ("<f8", (n,)),
                "<u4",
                "<i4",
                "<u4",
            ],
            "offsets": [
                0,
                4,
                4 + 8 * n,
                12 + 8 * n,
                12 + 16 * n,
                20 + 16 * n,
                20 + 24 * n,
                24 + 24 * n,
                28 + 24 * n,
            ],
            "itemsize": 32 + 24 * n,
        }
    )


def encode_trajectory(
    sec: int,
    nanosec: int,
    names: Sequence[str],
    q: FloatArray,
    dq: FloatArray,
    ddq: FloatArray,
    offsets_ns: Sequence[int],
) -> bytes:
    """trajectory_msgs/JointTrajectory bytes: rows of q, q̇, q̈ (P, n), point times [ns].

    Points after the first share one layout and are written as one numpy structured block.
    """
    w = Writer()
    w.time(sec, nanosec)
    w.string("")
    w.u32(len(names))
    for name in names:
        w.string(name)
    count = q.shape[0]
    w.u32(count)
    first = 0
    if count and (len(w.buf) - 4) % 8 == 0:  # first point starts 0 mod 8: write it plainly
        w.doubles(q[0])
        w.doubles(dq[0])
        w.doubles(ddq[0])
        w.u32(0)
        off = int(offsets_ns[0])
        w.time(off // 1_000_000_000, off % 1_000_000_000)
        first = 1
    rest = count - first
    if rest:
        n = q.shape[1]
        block = np.zeros(rest, dtype=_point_dtype(n))
        block["np"] = block["nv"] = block["na"] = n
        block["pos"], block["vel"], block["acc"] = q[first:], dq[first:], ddq[first:]
        t = np.asarray(offsets_ns[first:], dtype=np.int64)
        block["sec"], block["nsec"] = t // 1_000_000_000, t % 1_000_000_000
        w.buf += block.tobytes()
    return w.bytes()


def decode_trajectory(
    data: bytes,
) -> tuple[tuple[int, int], list[str], list[tuple[FloatArray, FloatArray, FloatArray, int]]]:
    """((sec, nanosec), joint names, [(positions, velocities, accelerations, t_ns)...])."""
    r = Reader(data)
    stamp = r.time()
    r.string()
    names = r.strings()
    points = []
    for _ in range(r.u32()):
        pos, vel, acc = r.doubles(), r.doubles(), r.doubles()
        r.doubles()  # effort
        sec, nsec = r.time()
        points.append((pos, vel, acc, sec * 1_000_000_000 + nsec))
    return stamp, names, points


def decode_trajectory_arrays(
    data: bytes,
    n: int,
) -> tuple[tuple[int, int], list[str], FloatArray, FloatArray, FloatArray, NDArray[np.int64]]:
    """JointTrajectory bytes as arrays: (stamp, names, q (P, n), q̇, q̈, point times [ns]).

    Points of n positions/velocities/accelerations and no effort are read in one numpy view
    (every point after the first has the same layout); anything else goes through the generic
    :func:`decode_trajectory` and raises CdrError when the sizes are not n.
    """
    r = Reader(data)
    stamp = r.time()
    r.string()
    names = r.strings()
    count = r.u32()
    rows: list[tuple[FloatArray, FloatArray, FloatArray, int]] = []
    if count and (r.pos - 4) % 8 == 0:  # the first point is laid out differently: read it
        pos, vel, acc = r.doubles(), r.doubles(), r.doubles()
        r.doubles()
        sec, nsec = r.time()
        rows.append((pos, vel, acc, sec * 1_000_000_000 + nsec))
    rest = count - len(rows)
    dt = _point_dtype(n)
    if rest and 0 <= len(data) - (r.pos + rest * dt.itemsize) < 8:  # (trailing padding)
        block = np.frombuffer(data, dtype=dt, count=rest, offset=r.pos)
        if (
            (block["np"] == n) & (block["nv"] == n) & (block["na"] == n) & (block["ne"] == 0)
        ).all():
            q, dq, ddq = block["pos"], block["vel"], block["acc"]
            t = block["sec"].astype(np.int64) * 1_000_000_000 + block["nsec"]
            if rows:
                p0 = rows[0]
                if not (p0[0].size == p0[1].size == p0[2].size == n):
                    raise CdrError("trajectory point sizes differ from the joint count")
                q = np.vstack([p0[0], q])
                dq = np.vstack([p0[1], dq])
                ddq = np.vstack([p0[2], ddq])
                t = np.concatenate([[p0[3]], t])
            return (
                stamp,
                names,
                q.astype(np.float64),
                dq.astype(np.float64),
                ddq.astype(np.float64),
                t,
            )
    stamp, names, points = decode_trajectory(data)
    for pos, vel, acc, _ in points:
        if not (pos.size == vel.size == acc.size == n):
            raise CdrError("trajectory point sizes differ from the joint count")
    if not points:
        empty = np.zeros((0, n))
        return stamp, names, empty, empty.copy(), empty.copy(), np.zeros(0, dtype=np.int64)
    return (
        stamp,
        names,
        np.array([p[0] for p in points]),
        np.array([p[1] for p in points]),
        np.array([p[2] for p in points]),
        np.array([p[3] for p in points], dtype=np.int64),
    )
