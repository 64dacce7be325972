"""Write a rosbag2 bag directory (MCAP storage, as ROS 2 Jazzy's rosbag2 lays it out).

``<dir>/<name>_0.mcap``: profile ``ros2``, one ``ros2msg`` schema per type, ``cdr`` channels with
``offered_qos_profiles`` and ``topic_type_hash`` metadata, zstd chunks, message and chunk
indexes, statistics and a summary; a ``rosbag2`` metadata record with the serialized bag info
(as rosbag2's ``update_metadata``). ``<dir>/metadata.yaml`` is written atomically at close.
"""

from __future__ import annotations

import os
import shutil
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import BinaryIO

from mcap import __version__ as mcap_version
from mcap.writer import CompressionType, Writer

from tvsmc_ros.bag import metadata as md
from tvsmc_ros.bag.schemas import full_type_name, schema_text, type_hash

PROFILE = "ros2"
LIBRARY = f"tvsmc_ros rosbag2-mcap writer (mcap-python {mcap_version})"
SCHEMA_ENCODING = "ros2msg"
MESSAGE_ENCODING = "cdr"
DEFAULT_CHUNK_SIZE = 1024 * 1024


class BagWriteError(RuntimeError):
    """The bag cannot be written (existing output, unknown topic, closed writer...)."""


def mcap_file_name(bag_dir: Path) -> str:
    """``<name>_0.mcap`` for the bag dir ``.../<name>``."""
    return f"{Path(bag_dir).name}_0.mcap"


@dataclass
class _Topic:
    name: str
    type: str
    channel_id: int
    offered_qos: tuple[md.OfferedQos, ...]
    type_hash: str
    count: int = 0


class BagWriter:
    """Context manager writing one rosbag2 MCAP bag directory.

    Parameters
    ----------
    path : path-like
        Bag directory to create. It must not exist, unless ``overwrite`` is set: then the new
        bag is staged in a sibling directory and replaces the old one only at :meth:`close`.
    overwrite : bool
        Replace an existing directory at close.
    chunk_size : int
        Uncompressed chunk size [bytes] at which a chunk is closed.
    compression : str
        ``"zstd"`` (default) or ``"none"``.
    custom_data : mapping of str to str, optional
        Written as metadata.yaml ``custom_data``.
    ros_distro : str
        Written as metadata.yaml ``ros_distro``.
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        *,
        overwrite: bool = False,
        chunk_size: int = DEFAULT_CHUNK_SIZE,
        compression: str = "zstd",
        custom_data: Mapping[str, str] | None = None,
        ros_distro: str = md.ROS_DISTRO,
    ) -> None:
        self.path = Path(path)
        if compression not in ("zstd", "none"):
            raise BagWriteError(f"compression={compression!r} refused: must be zstd or none")
        if chunk_size <= 0:
            raise BagWriteError(f"chunk_size={chunk_size!r} refused: must be > 0")
        if self.path.exists() and not overwrite:
            raise BagWriteError(f"output {self.path} exists (refusing to overwrite)")
        if self.path.exists() and not self.path.is_dir():
            raise BagWriteError(f"output {self.path} exists and is not a directory")
        if not self.path.parent.is_dir():
            raise BagWriteError(f"parent directory {self.path.parent} does not exist")
        self._replace = self.path.exists()
        self._work_dir = (
            self.path.parent / f".{self.path.name}.partial-{os.getpid()}"
            if self._replace
            else self.path
        )
        if self._work_dir.exists():
            raise BagWriteError(f"staging directory {self._work_dir} exists")
        self._work_dir.mkdir()
        self.file_name = mcap_file_name(self.path)
        self.custom_data: dict[str, str] = dict(custom_data or {})
        self._distro = ros_distro
        self._fh: BinaryIO = open(self._work_dir / self.file_name, "wb")  # noqa: SIM115
        self._mcap = Writer(
            self._fh,
            chunk_size=chunk_size,
            compression=CompressionType.ZSTD if compression == "zstd" else CompressionType.NONE,
        )
        self._mcap.start(profile=PROFILE, library=LIBRARY)
        self._schemas: dict[str, int] = {}
        self._topics: dict[str, _Topic] = {}
        self._start_ns: int | None = None
        self._end_ns = 0
        self._closed = False
        self.info: md.BagInfo | None = None

    # -- topics -------------------------------------------------------------------------------
    def add_topic(
        self,
        name: str,
        type_name: str,
        offered_qos: Sequence[md.OfferedQos] = (),
        *,
        type_description_hash: str | None = None,
        schema: str | None = None,
    ) -> None:
        """Declare a topic (channel). Idempotent for the same name and type.

        Parameters
        ----------
        name : str
            Topic name.
        type_name : str
            ``pkg/msg/Name`` (``pkg/Name`` accepted).
        offered_qos : sequence of OfferedQos
            Publishers' offered profiles.
        type_description_hash : str, optional
            ``RIHS01_...``; looked up in the installed type description when omitted.
        schema : str, optional
            ``ros2msg`` text; built from the installed ``.msg`` files when omitted.
        """
        self._check_open()
        type_full = full_type_name(type_name)
        known = self._topics.get(name)
        if known is not None:
            if known.type != type_full:
                raise BagWriteError(f"topic {name} already recorded as {known.type}")
            return
        if type_full not in self._schemas:
            text = schema_text(type_full) if schema is None else schema
            self._schemas[type_full] = self._mcap.register_schema(
                name=type_full, encoding=SCHEMA_ENCODING, data=text.encode("utf-8")
            )
        thash = type_hash(type_full) if type_description_hash is None else type_description_hash
        qos = tuple(offered_qos)
        channel_id = self._mcap.register_channel(
            topic=name,
            message_encoding=MESSAGE_ENCODING,
            schema_id=self._schemas[type_full],
            metadata={"offered_qos_profiles": md.dump_qos_list(qos), "topic_type_hash": thash},
        )
        self._topics[name] = _Topic(name, type_full, channel_id, qos, thash)

    @property
    def topics(self) -> tuple[str, ...]:
        """Declared topic names."""
        return tuple(self._topics)

    def counts(self) -> dict[str, int]:
        """Messages written so far per topic."""
        return {t.name: t.count for t in self._topics.values()}

    # -- messages -----------------------------------------------------------------------------
    def write(
        self,
        topic: str,
        data: bytes,
        log_time_ns: int,
        publish_time_ns: int | None = None,
        sequence: int = 0,
    ) -> None:
        """Append the exact serialized bytes ``data`` of one message on ``topic``.

        Parameters
        ----------
        topic : str
            A topic declared with :meth:`add_topic`.
        data : bytes
            CDR wire bytes, stored unchanged.
        log_time_ns : int
            Receive time [ns] (rosbag2 ``recv_timestamp``).
        publish_time_ns : int, optional
            Send time [ns]; ``log_time_ns`` when omitted.
        sequence : int
            Publisher sequence number, 0 when unknown.
        """
        t = self._topics.get(topic)
        if t is None:
            raise BagWriteError(f"unknown topic {topic!r}: call add_topic first")
        if self._closed:
            raise BagWriteError("bag writer is closed")
        if log_time_ns < 0:
            raise BagWriteError(f"log_time_ns={log_time_ns} refused: must be >= 0")
        pub = log_time_ns if publish_time_ns is None or publish_time_ns < 0 else publish_time_ns
        self._mcap.add_message(t.channel_id, log_time_ns, data, pub, sequence & 0xFFFFFFFF)
        t.count += 1
        if self._start_ns is None or log_time_ns < self._start_ns:
            self._start_ns = log_time_ns
        if log_time_ns > self._end_ns:
            self._end_ns = log_time_ns

    def flush(self) -> None:
        """Close the chunk in progress and push everything written so far to the OS."""
        self._check_open()
        self._mcap.flush()

    # -- closing ------------------------------------------------------------------------------
    def bag_info(self) -> md.BagInfo:
        """The metadata of what has been written so far."""
        start = self._start_ns or 0
        return md.BagInfo(
            relative_file_path=self.file_name,
            starting_time_ns=start,
            duration_ns=max(0, self._end_ns - start) if self._start_ns is not None else 0,
            topics=tuple(
                md.TopicRecord(t.name, t.type, t.offered_qos, t.type_hash, t.count)
                for t in self._topics.values()
            ),
            custom_data=self.custom_data,
            ros_distro=self._distro,
        )

    def close(self) -> md.BagInfo:
        """Finish the MCAP file (summary, indexes), write metadata.yaml; returns the bag info."""
        if self._closed:
            assert self.info is not None
            return self.info
        info = self.bag_info()
        serialized = md.dump_yaml(info.to_yaml_dict())
        self._mcap.add_metadata("rosbag2", {"serialized_metadata": serialized})
        self._mcap.finish()
        self._fh.flush()
        os.fsync(self._fh.fileno())
        self._fh.close()
        md.write_metadata(self._work_dir, info)
        self._closed = True
        self.info = info
        if self._replace:
            self._swap_in()
        return info

    def abort(self) -> None:
        """Drop a bag being written (nothing is left behind; an existing bag is kept)."""
        if self._closed:
            return
        self._closed = True
        self._fh.close()
        shutil.rmtree(self._work_dir, ignore_errors=True)

    def _swap_in(self) -> None:
        old = self.path.parent / f".{self.path.name}.old-{os.getpid()}"
        os.replace(self.path, old)
        os.replace(self._work_dir, self.path)
        shutil.rmtree(old, ignore_errors=True)

    def _check_open(self) -> None:
        if self._closed:
            raise BagWriteError("bag writer is closed")

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        if exc_type is None or issubclass(exc_type, KeyboardInterrupt):
            self.close()
        else:
            self.abort()
