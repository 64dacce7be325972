"""Rebuild a complete, indexed bag from the MCAP file of a recorder that was killed.

A SIGKILLed recorder leaves ``<name>_0.mcap`` without summary (and no metadata.yaml). The data
section is streamed record by record; every schema, channel and message of every complete
chunk (CRC checked) is kept, and the scan stops at the first broken or truncated record. The
result is written by :class:`~tvsmc_ros.bag.writer.BagWriter` into a new directory, or into a
staging directory that replaces the original bag only once it is complete.
"""

from __future__ import annotations

import os
import struct
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import BinaryIO

import yaml
import zstandard
from mcap.exceptions import EndOfFile, InvalidMagic, McapError
from mcap.records import Channel, Chunk, DataEnd, Footer, Message, Metadata, Schema
from mcap.stream_reader import StreamReader, breakup_chunk

from tvsmc_ros.bag.metadata import MetadataError, load_qos_list
from tvsmc_ros.bag.writer import BagWriteError, BagWriter


class RecoverError(RuntimeError):
    """The input cannot be recovered (missing, not MCAP, nothing readable, output exists)."""


@dataclass
class RecoveryReport:
    """What a recovery kept.

    Attributes
    ----------
    source : Path
        The MCAP file read.
    output : Path
        The bag directory written.
    message_count : int
        Messages kept.
    counts : dict of str to int
        Messages kept per topic.
    chunks : int
        Complete chunks read.
    complete : bool
        True when the file had its footer (nothing was lost).
    stopped_at : int or None
        Byte offset of the first broken record (None when the scan reached the end cleanly).
    reason : str
        Why the scan stopped early ("" when it did not).
    """

    source: Path
    output: Path
    message_count: int = 0
    counts: dict[str, int] = field(default_factory=dict)
    chunks: int = 0
    complete: bool = False
    stopped_at: int | None = None
    reason: str = ""


def find_mcap(bag: Path) -> Path:
    """The MCAP file of a bag directory (``<name>_0.mcap``, else its only ``.mcap``) or file."""
    if not bag.exists():
        raise RecoverError(f"{bag} does not exist")
    if bag.is_file():
        return bag
    preferred = bag / f"{bag.name}_0.mcap"
    if preferred.is_file():
        return preferred
    files = sorted(p for p in bag.glob("*.mcap") if p.is_file())
    if len(files) != 1:
        found = "no .mcap file" if not files else f"{len(files)} .mcap files"
        raise RecoverError(f"{bag} holds {found} (expected one)")
    return files[0]


#: what a broken or truncated record raises inside the mcap library
_BROKEN = (
    McapError,
    ValueError,
    EOFError,
    OSError,
    IndexError,
    KeyError,
    struct.error,
    zstandard.ZstdError,
)


class _Scan:
    """Streams the usable records of one MCAP file."""

    def __init__(self, fh: BinaryIO, size: int) -> None:
        self._fh = fh
        self._size = size
        self.chunks = 0
        self.complete = False
        self.stopped_at: int | None = None
        self.reason = ""
        self.custom_data: dict[str, str] = {}

    def records(self) -> Iterator[Schema | Channel | Message]:
        reader = StreamReader(
            self._fh, emit_chunks=True, validate_crcs=False, record_size_limit=self._size
        )
        it = iter(reader.records)
        offset = 0
        while True:
            try:
                record = next(it)
                inner = self._unpack(record)
            except StopIteration:
                return
            except InvalidMagic as exc:
                if offset == 0:
                    raise RecoverError("not an MCAP file (bad magic)") from exc
                self._stop(offset, "bad closing magic")
                return
            except _BROKEN as exc:
                if offset == 0 and self._fh.tell() <= 8:
                    raise RecoverError(f"not an MCAP file ({_describe(exc)})") from exc
                if isinstance(exc, EndOfFile) and offset == self._size:
                    self._stop(offset, "file ends without a summary")
                else:
                    self._stop(offset, _describe(exc))
                return
            offset = self._fh.tell()
            yield from inner
            if isinstance(record, DataEnd | Footer):
                self.complete = True
                return

    def _unpack(self, record: object) -> list[Schema | Channel | Message]:
        if isinstance(record, Chunk):
            inner = breakup_chunk(record, validate_crc=True)
            self.chunks += 1
            return [r for r in inner if isinstance(r, Schema | Channel | Message)]
        if isinstance(record, Metadata) and record.name == "rosbag2":
            self._read_custom(record)
        if isinstance(record, Schema | Channel | Message):
            return [record]
        return []

    def _read_custom(self, record: Metadata) -> None:
        try:
            doc = yaml.safe_load(record.metadata.get("serialized_metadata", "")) or {}
            custom = doc.get("custom_data") or {}
            self.custom_data = {str(k): str(v) for k, v in custom.items()}
        except (yaml.YAMLError, AttributeError):
            self.custom_data = {}

    def _stop(self, offset: int, reason: str) -> None:
        self.stopped_at = offset
        self.reason = reason


def _describe(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    name = type(exc).__name__
    return f"{name}: {text[0]}" if text else name


def recover(
    bag: str | os.PathLike[str], out: str | os.PathLike[str] | None = None
) -> RecoveryReport:
    """Rebuild a complete bag from ``bag`` (a bag directory or an MCAP file).

    Parameters
    ----------
    bag : path-like
        Bag directory (or its MCAP file) to recover.
    out : path-like, optional
        New bag directory (must not exist). Without it the bag directory is replaced in place,
        atomically, once the rebuilt bag is complete.

    Returns
    -------
    RecoveryReport
        What was kept.

    Raises
    ------
    RecoverError
        When nothing can be recovered or the output cannot be written; nothing is changed then.
    """
    bag = Path(bag)
    source = find_mcap(bag)
    if out is None:
        if not bag.is_dir():
            raise RecoverError(f"{bag} is a file: give --out DIR for the rebuilt bag")
        target, overwrite = bag, True
    else:
        target, overwrite = Path(out), False
        if target.exists():
            raise RecoverError(f"output {target} exists (refusing to overwrite)")
    size = source.stat().st_size
    if size == 0:
        raise RecoverError(f"{source} is empty")
    try:
        writer = BagWriter(target, overwrite=overwrite)
    except BagWriteError as exc:
        raise RecoverError(str(exc)) from exc
    report = RecoveryReport(source=source, output=target)
    try:
        with open(source, "rb") as fh:
            scan = _Scan(fh, size)
            _copy(scan, writer)
        report.chunks, report.complete = scan.chunks, scan.complete
        report.stopped_at, report.reason = scan.stopped_at, scan.reason
        report.counts = writer.counts()
        report.message_count = sum(report.counts.values())
        if report.message_count == 0 and not scan.complete:
            where = f" (first broken record at byte {scan.stopped_at}: {scan.reason})"
            raise RecoverError(f"no complete message in {source}{where if scan.reason else ''}")
        writer.custom_data = scan.custom_data
    except BaseException:
        writer.abort()
        raise
    writer.close()
    return report


def _copy(scan: _Scan, writer: BagWriter) -> None:
    schemas: dict[int, Schema] = {}
    topics: dict[int, str] = {}
    for record in scan.records():
        if isinstance(record, Schema):
            schemas.setdefault(record.id, record)
        elif isinstance(record, Channel):
            if record.id in topics:
                continue
            schema = schemas.get(record.schema_id)
            if schema is None:
                continue
            try:
                qos = load_qos_list(record.metadata.get("offered_qos_profiles", ""))
            except MetadataError:
                qos = []
            writer.add_topic(
                record.topic,
                schema.name,
                qos,
                type_description_hash=record.metadata.get("topic_type_hash", ""),
                schema=schema.data.decode("utf-8", errors="replace"),
            )
            topics[record.id] = record.topic
        elif record.channel_id in topics:
            writer.write(
                topics[record.channel_id],
                record.data,
                record.log_time,
                record.publish_time,
                record.sequence,
            )
