"""Read rosbag2 MCAP recordings without ROS: topics, raw messages in log-time order, chunks.

A bag is a rosbag2 directory (``metadata.yaml`` + ``.mcap`` files; without ``metadata.yaml``
every ``*.mcap`` of the directory is read in name order) or a bare ``.mcap`` file. Schemas,
channels and counts come from the MCAP files themselves (the summary section when present,
else a scan), so bags from rosbag2, rosbags and the ``mcap``/``mcap_ros2`` writers all read.

The MCAP container is parsed here (records, chunks, message indexes), with every length
checked against the bytes it claims, so that any hostile input -- empty, truncated, bit-flipped,
not MCAP, missing files -- raises :class:`BagError` with a one-line message, never another
exception, never a hang. Chunks are decompressed one at a time (zstd, lz4 or none), so memory is
bounded by the largest chunk plus what the caller keeps.
"""

from __future__ import annotations

import heapq
import re
import struct
import zlib
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np
import zstandard
from numpy.typing import NDArray

__all__ = [
    "Bag",
    "BagError",
    "ChunkData",
    "ByteViews",
    "MessageSpans",
    "RawMessage",
    "TopicInfo",
    "open_bag",
    "row_view",
]

MAGIC = b"\x89MCAP0\r\n"
MAX_CHUNK_BYTES = 1 << 30
"""Largest uncompressed chunk accepted [bytes]; larger sizes are taken as corruption."""
_MSG_HEADER = 22  # channel u16 + sequence u32 + log_time u64 + publish_time u64
_FOOTER_LEN = 1 + 8 + 20
_OP_HEADER, _OP_FOOTER, _OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE = 1, 2, 3, 4, 5
_OP_CHUNK, _OP_MSG_INDEX, _OP_STATISTICS, _OP_DATA_END = 6, 7, 11, 15
_UNCHUNKED_BATCH = 4096


class BagError(Exception):
    """A bag cannot be read as asked; the message is one line naming the file and the cause."""

    def __init__(self, message: object = "") -> None:
        # one line whatever the cause's text (library messages can carry newlines)
        super().__init__(" ".join(str(message).split()))


@dataclass(frozen=True)
class TopicInfo:
    """One topic of a bag.

    Attributes
    ----------
    name : str
        Topic name.
    type : str
        Message type, ``pkg/msg/Name``.
    encoding : str
        Message encoding (``cdr`` for ROS 2).
    count : int
        Number of messages.
    """

    name: str
    type: str
    encoding: str
    count: int


@dataclass(frozen=True)
class RawMessage:
    """One serialized message: topic, log and publish time [ns], CDR bytes."""

    topic: str
    log_time: int
    publish_time: int
    data: bytes


@dataclass(frozen=True)
class MessageSpans:
    """Where one channel's messages lie in a decompressed chunk (arrays of equal length).

    Attributes
    ----------
    start : ndarray of int64
        Offset of each message's CDR bytes in :attr:`ChunkData.buf` [bytes].
    length : ndarray of int64
        Length of each message's CDR bytes [bytes].
    log_time, publish_time : ndarray of int64
        Record times [ns].
    """

    start: NDArray[np.int64]
    length: NDArray[np.int64]
    log_time: NDArray[np.int64]
    publish_time: NDArray[np.int64]


@dataclass(frozen=True)
class ChunkData:
    """A decompressed chunk: its bytes and, per wanted topic, the spans of its messages.

    ``walked`` is True when the spans came from walking the chunk's records (no usable message
    index): the walk may declare schemas and channels, which changes later chunks' reading.
    """

    buf: NDArray[np.uint8]
    spans: dict[str, MessageSpans]
    where: str
    walked: bool = False


@dataclass
class _Channel:
    topic: str
    type: str
    encoding: str


@dataclass
class _ChunkRef:
    offset: int  # file offset of the chunk record
    data_offset: int  # file offset of the compressed records
    data_len: int
    uncompressed_size: int
    crc: int
    compression: str
    start_time: int
    end_time: int
    index: dict[int, tuple[int, int]] = field(default_factory=dict)  # channel -> (offset, len)


@dataclass
class _Unchunked:
    log_time: int
    publish_time: int
    channel: int
    offset: int
    length: int


class _Fields:
    """Bounds-checked little-endian field reader over a bytes-like record body."""

    __slots__ = ("buf", "pos", "end", "what")

    def __init__(
        self, buf: bytes | memoryview, what: str, pos: int = 0, end: int | None = None
    ) -> None:
        self.buf = buf
        self.pos = pos
        self.end = len(buf) if end is None else end
        self.what = what

    def take(self, n: int) -> bytes:
        if n < 0 or self.pos + n > self.end:
            raise BagError(f"{self.what}: field runs past the end of its record")
        out = bytes(self.buf[self.pos : self.pos + n])
        self.pos += n
        return out

    def unpack(self, fmt: str) -> tuple[int, ...]:
        return struct.unpack("<" + fmt, self.take(struct.calcsize("<" + fmt)))

    def u16(self) -> int:
        return self.unpack("H")[0]

    def u32(self) -> int:
        return self.unpack("I")[0]

    def u64(self) -> int:
        return self.unpack("Q")[0]

    def string(self) -> str:
        raw = self.take(self.u32())
        try:
            return raw.decode("utf-8")
        except UnicodeDecodeError as exc:
            raise BagError(f"{self.what}: string is not UTF-8") from exc


class _McapFile:
    """One MCAP file: validated envelope, pass-1 record scan (chunks are not decompressed)."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.name = path.name
        try:
            self.size = path.stat().st_size
            self.fh: BinaryIO = path.open("rb")
        except OSError as exc:
            raise BagError(f"{path}: cannot open ({exc.strerror or exc})") from exc
        self.schemas: dict[int, str] = {}
        self.channels: dict[int, _Channel] = {}
        self.chunks: list[_ChunkRef] = []
        self.unchunked: list[_Unchunked] = []
        self.counts: dict[int, int] | None = None
        self._zstd: zstandard.ZstdDecompressor | None = None
        self._check_envelope()
        self._scan()
        self._read_summary()

    def close(self) -> None:
        self.fh.close()

    def read_at(self, offset: int, n: int) -> bytes:
        if offset < 0 or n < 0 or offset + n > self.size:
            raise BagError(f"{self.name}: record at byte {offset} runs past the end of the file")
        self.fh.seek(offset)
        out = self.fh.read(n)
        if len(out) != n:
            raise BagError(f"{self.name}: short read at byte {offset} (file changed?)")
        return out

    def _check_envelope(self) -> None:
        if self.size == 0:
            raise BagError(f"{self.name}: empty file, not an MCAP bag")
        head = self.read_at(0, min(8, self.size))
        if head != MAGIC:
            raise BagError(f"{self.name}: not an MCAP file (bad magic bytes)")
        if self.size < 16 + _FOOTER_LEN or self.read_at(self.size - 8, 8) != MAGIC:
            raise BagError(
                f"{self.name}: truncated or unfinished MCAP file (no end magic); "
                "try `tvsmc recover`"
            )
        foot = self.read_at(self.size - 8 - _FOOTER_LEN, _FOOTER_LEN)
        op, length = struct.unpack_from("<BQ", foot)
        if op != _OP_FOOTER or length != 20:
            raise BagError(f"{self.name}: corrupt MCAP footer")
        self.summary_start = struct.unpack_from("<Q", foot, 9)[0]
        if self.summary_start > self.size - 8 - _FOOTER_LEN:
            raise BagError(f"{self.name}: corrupt MCAP footer (summary offset out of range)")

    def _records(self, start: int, stop: int) -> Iterator[tuple[int, int, int]]:
        """(opcode, body offset, body length) of the records in [start, stop)."""
        pos = start
        while pos < stop:
            if pos + 9 > stop:
                raise BagError(f"{self.name}: record header at byte {pos} is cut off")
            op, length = struct.unpack("<BQ", self.read_at(pos, 9))
            if pos + 9 + length > stop:
                raise BagError(f"{self.name}: record at byte {pos} runs past its section")
            yield op, pos + 9, length
            pos += 9 + length

    def _scan(self) -> None:
        stop = self.size - 8 - _FOOTER_LEN
        if self.summary_start:
            stop = self.summary_start
        first = True
        current: _ChunkRef | None = None
        for op, body, length in self._records(8, stop):
            if first:
                if op != _OP_HEADER:
                    raise BagError(f"{self.name}: first record is not an MCAP header")
                first = False
                continue
            if op == _OP_MSG_INDEX:
                if current is not None and length >= 6:
                    chan = struct.unpack("<H", self.read_at(body, 2))[0]
                    current.index[chan] = (body, length)
                continue
            current = None
            if op == _OP_CHUNK:
                current = self._chunk_ref(body, length)
                self.chunks.append(current)
            elif op == _OP_SCHEMA:
                self._add_schema(_Fields(self.read_at(body, length), f"{self.name} schema"))
            elif op == _OP_CHANNEL:
                self._add_channel(_Fields(self.read_at(body, length), f"{self.name} channel"))
            elif op == _OP_MESSAGE:
                if length < _MSG_HEADER:
                    raise BagError(f"{self.name}: message record at byte {body - 9} too short")
                chan, _seq, log_t, pub_t = struct.unpack("<HIQQ", self.read_at(body, _MSG_HEADER))
                self.unchunked.append(
                    _Unchunked(log_t, pub_t, chan, body + _MSG_HEADER, length - _MSG_HEADER)
                )
            elif op == _OP_DATA_END:
                break
        if first:
            raise BagError(f"{self.name}: no MCAP header record")

    def _chunk_ref(self, body: int, length: int) -> _ChunkRef:
        f = _Fields(self.read_at(body, min(length, 4096)), f"{self.name} chunk at byte {body - 9}")
        start_t, end_t, usize = f.unpack("QQQ")
        crc = f.u32()
        compression = f.string()
        data_len = f.u64()
        data_offset = body + f.pos
        if data_offset + data_len != body + length:
            raise BagError(f"{self.name}: chunk at byte {body - 9} has inconsistent lengths")
        if usize > MAX_CHUNK_BYTES:
            raise BagError(f"{self.name}: chunk at byte {body - 9} claims {usize} bytes")
        return _ChunkRef(body - 9, data_offset, data_len, usize, crc, compression, start_t, end_t)

    def _add_schema(self, f: _Fields) -> None:
        sid = f.u16()
        name = f.string()
        f.string()  # encoding
        self.schemas[sid] = name

    def _add_channel(self, f: _Fields) -> None:
        cid, sid = f.u16(), f.u16()
        topic = f.string()
        encoding = f.string()
        if sid not in self.schemas:
            raise BagError(f"{self.name}: channel {topic!r} refers to unknown schema {sid}")
        self.channels[cid] = _Channel(topic, self.schemas[sid], encoding)

    def _read_summary(self) -> None:
        if not self.summary_start:
            return
        stop = self.size - 8 - _FOOTER_LEN
        for op, body, length in self._records(self.summary_start, stop):
            if op == _OP_SCHEMA:
                self._add_schema(_Fields(self.read_at(body, length), f"{self.name} schema"))
            elif op == _OP_CHANNEL:
                self._add_channel(_Fields(self.read_at(body, length), f"{self.name} channel"))
            elif op == _OP_STATISTICS:
                f = _Fields(self.read_at(body, length), f"{self.name} statistics")
                f.unpack("QHIIII")
                f.unpack("QQ")
                n = f.u32()
                if n % 10:
                    raise BagError(f"{self.name}: corrupt statistics record")
                counts = {}
                for _ in range(n // 10):
                    cid = f.u16()
                    counts[cid] = f.u64()
                self.counts = counts

    def decompress(self, ref: _ChunkRef) -> bytes:
        where = f"{self.name}: chunk at byte {ref.offset}"
        raw = self.read_at(ref.data_offset, ref.data_len)
        try:
            if ref.compression == "":
                out = raw
            elif ref.compression == "zstd":
                if self._zstd is None:  # one context per file, reused for every chunk
                    self._zstd = zstandard.ZstdDecompressor()
                out = self._zstd.decompress(raw, max_output_size=max(ref.uncompressed_size, 1))
            elif ref.compression == "lz4":
                import lz4.frame  # a dependency of mcap; only needed for lz4 bags

                out = lz4.frame.decompress(raw)
            else:
                raise BagError(f"{where}: unsupported compression {ref.compression!r}")
        except BagError:
            raise
        except Exception as exc:  # zstd/lz4 raise their own error types on corrupt data
            raise BagError(f"{where}: {ref.compression} data is corrupt ({exc})") from exc
        if len(out) != ref.uncompressed_size:
            raise BagError(
                f"{where}: decompressed to {len(out)} bytes, not {ref.uncompressed_size}"
            )
        if ref.crc and zlib.crc32(out) != ref.crc:
            raise BagError(f"{where}: CRC mismatch (corrupt chunk)")
        return out


def _wanted_ids(mf: _McapFile, topics: frozenset[str] | None) -> set[int]:
    return {cid for cid, ch in mf.channels.items() if topics is None or ch.topic in topics}


class ByteViews:
    """Typed views of a byte buffer at *every* byte offset (unaligned, stride 1 byte).

    ``gather(code, starts, offsets)`` reads the values of dtype ``code`` (e.g. ``"<u8"``,
    ``">f8"``, ``"u1"``) at byte ``starts[i] + offsets[j]`` into an (N, M) array with one fancy
    index, the fast path of the column decoders.
    """

    def __init__(self, buf: NDArray[np.uint8]) -> None:
        self.buf = buf
        self._views: dict[str, NDArray[Any]] = {}

    def typed(self, code: str) -> NDArray[Any]:
        """The stride-1 view of dtype ``code``."""
        view = self._views.get(code)
        if view is None:
            dt = np.dtype(code)
            n = max(self.buf.size - dt.itemsize + 1, 0)
            view = np.ndarray((n,), dtype=dt, buffer=self.buf, offset=0, strides=(1,))
            self._views[code] = view
        return view

    def gather(
        self, code: str, starts: NDArray[np.int64], offsets: NDArray[np.int64]
    ) -> NDArray[Any]:
        """Values of dtype ``code`` at ``starts[:, None] + offsets[None, :]`` -> (N, M)."""
        out: NDArray[Any] = self.typed(code)[starts[:, None] + offsets[None, :]]
        return out

    def at(self, code: str, idx: NDArray[np.int64]) -> NDArray[np.int64]:
        """Integers of dtype ``code`` at byte offsets ``idx`` -> (N,) int64."""
        return self.typed(code)[idx].astype(np.int64)


def row_view(buf: NDArray[np.uint8], starts: NDArray[np.int64], length: int) -> NDArray[np.uint8]:
    """(N, length) bytes at ``starts`` of ``buf``: a zero-copy strided view when the starts are
    evenly spaced (a regular recording), else one row gather. Bounds are the caller's check."""
    if starts.size > 1:
        step = int(starts[1] - starts[0])
        if step >= length and np.all(np.diff(starts) == step):
            return np.lib.stride_tricks.as_strided(
                buf[int(starts[0]) :], (starts.size, length), (step, 1), writeable=False
            )
    view = np.lib.stride_tricks.as_strided(buf, (buf.size - length + 1, length), (1, 1))
    return view[starts]


def _typed(buf: NDArray[np.uint8], code: str) -> NDArray[Any]:
    """Zero-copy view of dtype ``code`` at every byte offset of ``buf`` (unaligned, stride 1)."""
    dt = np.dtype(code)
    n = max(buf.size - dt.itemsize + 1, 0)
    return np.ndarray((n,), dtype=dt, buffer=buf, offset=0, strides=(1,))


def _header_fields(
    buf: NDArray[np.uint8], off: NDArray[np.int64]
) -> Callable[[str, int], NDArray[Any]]:
    """``field(code, k)``: the value of dtype ``code`` at byte ``off[i] + k`` of ``buf`` for
    every i -- a zero-copy strided view when the offsets are evenly spaced (a regular
    recording), else one gather. The caller checks ``off + k + itemsize <= buf.size``."""
    n = off.size
    step = int(off[1] - off[0]) if n > 1 else 0
    if n > 1 and step > 0 and bool(np.all(np.diff(off) == step)):
        first = int(off[0])
        return lambda code, k: np.ndarray(
            (n,), dtype=code, buffer=buf, offset=first + k, strides=(step,)
        )
    return lambda code, k: _typed(buf, code)[off + k]


def _sorted(s: MessageSpans) -> MessageSpans:
    order = np.argsort(s.log_time, kind="stable")
    return MessageSpans(s.start[order], s.length[order], s.log_time[order], s.publish_time[order])


class Bag:
    """A rosbag2 MCAP recording opened for reading (use :func:`open_bag`).

    Parameters
    ----------
    path : str or Path
        Bag directory or ``.mcap`` file.
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self._files: list[_McapFile] = []
        self._topics: dict[str, TopicInfo] | None = None
        try:
            for f in _mcap_paths(self.path):
                self._files.append(_McapFile(f))
        except BaseException:
            self.close()
            raise

    def __enter__(self) -> Bag:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Close the files."""
        for f in self._files:
            f.close()

    def custom_data(self) -> dict[str, str]:
        """The ``custom_data`` mapping of the bag's ``metadata.yaml`` (empty when absent).

        Only flat ``key: value`` entries are read (no YAML library needed).
        """
        meta = self.path / "metadata.yaml" if self.path.is_dir() else None
        if meta is None or not meta.is_file():
            return {}
        try:
            lines = meta.read_text(encoding="utf-8").splitlines()
        except (OSError, UnicodeDecodeError):
            return {}
        out: dict[str, str] = {}
        for i, line in enumerate(lines):
            if line.strip() != "custom_data:":
                continue
            indent = len(line) - len(line.lstrip())
            for item in lines[i + 1 :]:
                depth = len(item) - len(item.lstrip())
                if not item.strip() or depth <= indent or ":" not in item:
                    break
                key, value = item.strip().split(":", 1)
                out[key.strip()] = value.strip().strip("'\"")
            break
        return out

    # -- topics -------------------------------------------------------------------------------

    def topics(self) -> dict[str, TopicInfo]:
        """Topic name -> :class:`TopicInfo` (counts from the summaries, else from a scan).

        Computed once per open bag (a scan decompresses every chunk).
        """
        if self._topics is not None:
            return dict(self._topics)
        counts: dict[str, int] = {}
        kinds: dict[str, _Channel] = {}
        for mf in self._files:
            per_file = mf.counts
            if per_file is None:
                per_file = self._count_by_scan(mf)
            for cid, ch in mf.channels.items():
                kinds.setdefault(ch.topic, ch)
                counts[ch.topic] = counts.get(ch.topic, 0) + per_file.get(cid, 0)
        self._topics = {
            name: TopicInfo(name, ch.type, ch.encoding, counts[name]) for name, ch in kinds.items()
        }
        return dict(self._topics)

    def require(self, topic: str, msg_type: str) -> TopicInfo:
        """The topic's info, checked to carry ``msg_type`` in CDR.

        Raises
        ------
        BagError
            When the topic is absent or has another type or encoding.
        """
        info = self.topics().get(topic)
        if info is None:
            raise BagError(f"{self.path}: no topic {topic!r} in the bag")
        if info.type != msg_type or info.encoding != "cdr":
            raise BagError(
                f"{self.path}: topic {topic!r} carries {info.type} ({info.encoding}), "
                f"expected {msg_type} (cdr)"
            )
        return info

    def _count_by_scan(self, mf: _McapFile) -> dict[int, int]:
        counts: dict[int, int] = {}
        for u in mf.unchunked:
            counts[u.channel] = counts.get(u.channel, 0) + 1
        for ref in mf.chunks:
            for cid, spans in self._chunk_spans(mf, ref, None)[1].items():
                counts[cid] = counts.get(cid, 0) + spans.start.size
        return counts

    # -- chunks -------------------------------------------------------------------------------

    def _chunk_spans(
        self, mf: _McapFile, ref: _ChunkRef, topics: frozenset[str] | None
    ) -> tuple[NDArray[np.uint8], dict[int, MessageSpans], bool]:
        raw = mf.decompress(ref)
        buf = np.frombuffer(raw, dtype=np.uint8)
        where = f"{mf.name}: chunk at byte {ref.offset}"
        if ref.index and all(c in mf.channels for c in ref.index):
            spans = self._spans_from_index(mf, ref, buf, _wanted_ids(mf, topics), where)
            if spans is not None:
                return buf, spans, False
        spans = self._spans_by_walk(mf, raw, where)
        wanted = _wanted_ids(mf, topics)
        return buf, {cid: s for cid, s in spans.items() if cid in wanted}, True

    def _spans_from_index(
        self,
        mf: _McapFile,
        ref: _ChunkRef,
        buf: NDArray[np.uint8],
        wanted: set[int],
        where: str,
    ) -> dict[int, MessageSpans] | None:
        out: dict[int, MessageSpans] = {}
        for cid, (body, length) in ref.index.items():
            if cid not in wanted:
                continue
            f = _Fields(mf.read_at(body, length), f"{where} message index")
            f.u16()
            n = f.u32()
            if n % 16 or 6 + n > length:
                return None
            pairs = np.frombuffer(f.take(n), dtype="<u8").reshape(-1, 2)
            off = pairs[:, 1].astype(np.int64)
            if off.size == 0:
                continue
            if off.min() < 0 or off.max() + 9 + _MSG_HEADER > buf.size:
                return None
            field = _header_fields(buf, off)
            rec_len = field("<u8", 1).astype(np.int64)
            if not np.all(field("u1", 0) == _OP_MESSAGE) or np.any(rec_len < _MSG_HEADER):
                return None
            if np.any(off + 9 + rec_len > buf.size) or np.any(field("<u2", 9) != cid):
                return None
            log_t = field("<u8", 15).astype(np.int64)
            spans = MessageSpans(
                start=off + 9 + _MSG_HEADER,
                length=rec_len - _MSG_HEADER,
                log_time=log_t,
                publish_time=field("<u8", 23).astype(np.int64),
            )
            out[cid] = spans if np.all(np.diff(log_t) >= 0) else _sorted(spans)
        return out

    def _spans_by_walk(
        self,
        mf: _McapFile,
        raw: bytes,
        where: str,
    ) -> dict[int, MessageSpans]:
        acc: dict[int, list[tuple[int, int, int, int]]] = {}
        pos, size = 0, len(raw)
        unpack_head = struct.Struct("<BQ").unpack_from
        unpack_msg = struct.Struct("<HIQQ").unpack_from
        while pos < size:
            if pos + 9 > size:
                raise BagError(f"{where}: record header cut off at offset {pos}")
            op, length = unpack_head(raw, pos)
            body = pos + 9
            if body + length > size:
                raise BagError(f"{where}: record at offset {pos} runs past the chunk")
            if op == _OP_MESSAGE:
                if length < _MSG_HEADER:
                    raise BagError(f"{where}: message record at offset {pos} too short")
                cid, _seq, log_t, pub_t = unpack_msg(raw, body)
                acc.setdefault(cid, []).append(
                    (log_t, pub_t, body + _MSG_HEADER, length - _MSG_HEADER)
                )
            elif op == _OP_SCHEMA:
                mf._add_schema(_Fields(raw, f"{where} schema", body, body + length))
            elif op == _OP_CHANNEL:
                mf._add_channel(_Fields(raw, f"{where} channel", body, body + length))
            pos = body + length
        out: dict[int, MessageSpans] = {}
        for cid, rows in acc.items():
            if cid not in mf.channels:
                raise BagError(f"{where}: message on undeclared channel {cid}")
            arr = np.asarray(rows, dtype=np.int64).reshape(-1, 4)
            order = np.argsort(arr[:, 0], kind="stable")
            arr = arr[order]
            out[cid] = MessageSpans(arr[:, 2], arr[:, 3], arr[:, 0], arr[:, 1])
        return out

    def chunks(self, topics: Iterable[str] | None = None) -> Iterator[ChunkData]:
        """Decompressed chunks, in file order, with the spans of the wanted topics' messages.

        Chunks whose message indexes show none of the wanted topics are not decompressed.
        Within a chunk each topic's spans are in log-time order; across chunks the order is the
        file's (a recorder writes chunks in time order). Each file's messages outside chunks
        follow its chunks, in batches.

        Parameters
        ----------
        topics : iterable of str, optional
            Topics to report; all when None.

        Yields
        ------
        ChunkData
        """
        wanted_topics = None if topics is None else frozenset(topics)
        for file_no in range(len(self._files)):
            for _file_no, chunk_no, _size in self.chunk_list(wanted_topics, file_no):
                yield self.read_chunk(file_no, chunk_no, wanted_topics)
            yield from self.unchunked(file_no, wanted_topics)

    @property
    def file_count(self) -> int:
        """Number of MCAP files of the bag."""
        return len(self._files)

    def chunk_list(
        self, topics: Iterable[str] | None = None, file_no: int | None = None
    ) -> list[tuple[int, int, int]]:
        """The chunks :meth:`chunks` reads, in its order, without decompressing any.

        Parameters
        ----------
        topics : iterable of str, optional
            Topics wanted; all when None.
        file_no : int, optional
            Only this file (index in the bag's file order); all files when None.

        Returns
        -------
        list of (int, int, int)
            (file number, chunk number in the file, uncompressed size [bytes]) per chunk.
        """
        wanted_topics = None if topics is None else frozenset(topics)
        numbers = range(len(self._files)) if file_no is None else [file_no]
        out = []
        for fn in numbers:
            mf = self._files[fn]
            wanted = _wanted_ids(mf, wanted_topics)
            for k, ref in enumerate(mf.chunks):
                known = ref.index and all(c in mf.channels for c in ref.index)
                if not (known and not wanted.intersection(ref.index)):
                    out.append((fn, k, ref.uncompressed_size))
        return out

    def read_chunk(
        self, file_no: int, chunk_no: int, topics: Iterable[str] | None = None
    ) -> ChunkData:
        """One chunk of :meth:`chunk_list`, decompressed, with the wanted topics' spans.

        Raises
        ------
        BagError
            On corrupt data.
        """
        mf = self._files[file_no]
        wanted_topics = None if topics is None else frozenset(topics)
        return self._chunk_data(mf, mf.chunks[chunk_no], wanted_topics)

    def unchunked(self, file_no: int, topics: Iterable[str] | None = None) -> Iterator[ChunkData]:
        """The messages of a file that lie outside chunks, in batches (as :meth:`chunks`)."""
        wanted_topics = None if topics is None else frozenset(topics)
        yield from self._unchunked_batches(self._files[file_no], wanted_topics)

    def reopen(self) -> None:
        """Give this object its own file handles (call in a forked child process: the handles
        inherited from the parent share their file position with it)."""
        for mf in self._files:
            try:
                mf.fh = mf.path.open("rb")
            except OSError as exc:
                raise BagError(f"{mf.path}: cannot open ({exc.strerror or exc})") from exc

    def _chunk_data(
        self, mf: _McapFile, ref: _ChunkRef, topics: frozenset[str] | None
    ) -> ChunkData:
        buf, spans, walked = self._chunk_spans(mf, ref, topics)
        topic_spans = {mf.channels[c].topic: s for c, s in spans.items()}
        return ChunkData(buf, topic_spans, mf.name, walked)

    def _unchunked_batches(
        self, mf: _McapFile, topics: frozenset[str] | None
    ) -> Iterator[ChunkData]:
        for i in range(0, len(mf.unchunked), _UNCHUNKED_BATCH):
            batch = [
                u
                for u in mf.unchunked[i : i + _UNCHUNKED_BATCH]
                if u.channel in mf.channels
                and (topics is None or mf.channels[u.channel].topic in topics)
            ]
            parts, starts, pos = [], [], 0
            for u in batch:
                parts.append(mf.read_at(u.offset, u.length))
                starts.append(pos)
                pos += u.length
            buf = np.frombuffer(b"".join(parts), dtype=np.uint8)
            per: dict[str, list[int]] = {}
            for k, u in enumerate(batch):
                per.setdefault(mf.channels[u.channel].topic, []).append(k)
            spans = {}
            for topic, ks in per.items():
                sel = [batch[k] for k in ks]
                spans[topic] = MessageSpans(
                    np.asarray([starts[k] for k in ks], dtype=np.int64),
                    np.asarray([u.length for u in sel], dtype=np.int64),
                    np.asarray([u.log_time for u in sel], dtype=np.int64),
                    np.asarray([u.publish_time for u in sel], dtype=np.int64),
                )
            if spans:
                yield ChunkData(buf, spans, f"{mf.name} (unchunked messages)")

    # -- raw messages -------------------------------------------------------------------------

    def messages(self, topics: Iterable[str] | None = None) -> Iterator[RawMessage]:
        """Raw messages of the wanted topics in log-time order (ties: file order).

        Chunks are merged lazily: a chunk is decompressed when its start time is reached.

        Parameters
        ----------
        topics : iterable of str, optional
            Topics to report; all when None.

        Yields
        ------
        RawMessage
        """
        wanted_topics = None if topics is None else frozenset(topics)
        for mf in self._files:
            yield from self._file_messages(mf, wanted_topics)

    def _file_messages(self, mf: _McapFile, topics: frozenset[str] | None) -> Iterator[RawMessage]:
        refs = sorted(range(len(mf.chunks)), key=lambda i: (mf.chunks[i].start_time, i))
        heap: list[tuple[int, int, int, int, str, bytes]] = []
        seq = 0
        for u in mf.unchunked:
            ch = mf.channels.get(u.channel)
            if ch is None:
                raise BagError(f"{mf.name}: message on undeclared channel {u.channel}")
            if topics is None or ch.topic in topics:
                data = mf.read_at(u.offset, u.length)
                heap.append((u.log_time, seq, u.publish_time, 0, ch.topic, data))
                seq += 1
        heapq.heapify(heap)
        k = 0
        while k < len(refs) or heap:
            while k < len(refs) and (not heap or mf.chunks[refs[k]].start_time <= heap[0][0]):
                ref = mf.chunks[refs[k]]
                k += 1
                buf, spans, _walked = self._chunk_spans(mf, ref, topics)
                raw = buf.tobytes()
                for cid, s in spans.items():
                    topic = mf.channels[cid].topic
                    for j in range(s.start.size):
                        a, n = int(s.start[j]), int(s.length[j])
                        item = (int(s.log_time[j]), seq, int(s.publish_time[j]), 0, topic)
                        heapq.heappush(heap, (*item, raw[a : a + n]))
                        seq += 1
            if heap:
                log_t, _s, pub_t, _z, topic, data = heapq.heappop(heap)
                yield RawMessage(topic, log_t, pub_t, data)


_REL_PATH_RE = re.compile(r"^\s*-\s*(['\"]?)(.+?)\1\s*$")


def _metadata_files(meta: Path) -> list[str]:
    """The ``relative_file_paths`` list and storage id of a rosbag2 ``metadata.yaml``."""
    try:
        text = meta.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise BagError(f"{meta}: cannot read ({exc})") from exc
    if re.search(r"storage_identifier:\s*['\"]?sqlite3", text):
        raise BagError(f"{meta}: sqlite3 bags are not supported (MCAP only)")
    lines = text.splitlines()
    files: list[str] = []
    for i, line in enumerate(lines):
        if line.strip() == "relative_file_paths:":
            indent = len(line) - len(line.lstrip())
            for item in lines[i + 1 :]:
                m = _REL_PATH_RE.match(item)
                if m is None or len(item) - len(item.lstrip()) < indent:
                    break
                files.append(m.group(2))
            break
    if not files:
        raise BagError(f"{meta}: no relative_file_paths listed")
    return files


def _mcap_paths(path: Path) -> list[Path]:
    if path.is_file():
        return [path]
    if not path.exists():
        raise BagError(f"{path}: no such bag (file or directory)")
    if not path.is_dir():
        raise BagError(f"{path}: not a bag file or directory")
    meta = path / "metadata.yaml"
    if meta.is_file():
        out = []
        for rel in _metadata_files(meta):
            f = path / rel
            if not f.is_file():
                raise BagError(f"{path}: file {rel!r} listed in metadata.yaml is missing")
            out.append(f)
        return out
    found = sorted(path.glob("*.mcap"))
    if not found:
        raise BagError(f"{path}: no metadata.yaml and no .mcap file in the directory")
    return found


def open_bag(path: str | Path) -> Bag:
    """Open a bag directory or ``.mcap`` file for reading.

    Parameters
    ----------
    path : str or Path
        rosbag2 directory or ``.mcap`` file.

    Returns
    -------
    Bag

    Raises
    ------
    BagError
        On a missing path or file, an empty, truncated, corrupt or non-MCAP file.
    """
    return Bag(path)
