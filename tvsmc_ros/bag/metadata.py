"""rosbag2 ``metadata.yaml`` (version 9, as Jazzy writes it) and the offered-QoS YAML.

Pure Python (no rclpy): the recorder converts rclpy QoS profiles into :class:`OfferedQos`.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

METADATA_FILE = "metadata.yaml"
METADATA_VERSION = 9
STORAGE_ID = "mcap"
ROS_DISTRO = "jazzy"
#: rmw's RMW_DURATION_INFINITE as rosbag2 writes it: {sec: 9223372036, nsec: 854775807}
INFINITE_NS = 2**63 - 1
_NS = 1_000_000_000


class MetadataError(ValueError):
    """A metadata document or offered-QoS text is malformed."""


def _duration(ns: int) -> dict[str, int]:
    return {"sec": ns // _NS, "nsec": ns % _NS}


def _duration_ns(node: Any, what: str) -> int:
    if not isinstance(node, Mapping) or "sec" not in node or "nsec" not in node:
        raise MetadataError(f"{what} must be a mapping with sec and nsec")
    return int(node["sec"]) * _NS + int(node["nsec"])


@dataclass(frozen=True)
class OfferedQos:
    """One publisher's offered QoS, with the policy names rmw's ``*_to_str`` gives.

    Attributes
    ----------
    history : str
        ``keep_last``, ``keep_all``, ``system_default`` or ``unknown``.
    depth : int
        History depth.
    reliability : str
        ``reliable``, ``best_effort``, ``system_default``, ``best_available`` or ``unknown``.
    durability : str
        ``volatile``, ``transient_local``, ``system_default``, ``best_available`` or ``unknown``.
    deadline_ns, lifespan_ns, liveliness_lease_duration_ns : int
        Durations [ns]; :data:`INFINITE_NS` for infinite.
    liveliness : str
        ``automatic``, ``manual_by_topic``, ``system_default``, ``best_available`` or
        ``unknown``.
    avoid_ros_namespace_conventions : bool
        The rmw flag of the same name.
    """

    history: str = "keep_last"
    depth: int = 10
    reliability: str = "reliable"
    durability: str = "volatile"
    deadline_ns: int = INFINITE_NS
    lifespan_ns: int = INFINITE_NS
    liveliness: str = "automatic"
    liveliness_lease_duration_ns: int = INFINITE_NS
    avoid_ros_namespace_conventions: bool = False

    def to_yaml_dict(self) -> dict[str, Any]:
        """The mapping rosbag2 (metadata version 9) writes for one profile, in its key order."""
        return {
            "history": self.history,
            "depth": int(self.depth),
            "reliability": self.reliability,
            "durability": self.durability,
            "deadline": _duration(self.deadline_ns),
            "lifespan": _duration(self.lifespan_ns),
            "liveliness": self.liveliness,
            "liveliness_lease_duration": _duration(self.liveliness_lease_duration_ns),
            "avoid_ros_namespace_conventions": bool(self.avoid_ros_namespace_conventions),
        }

    @classmethod
    def from_yaml_dict(cls, node: Any) -> OfferedQos:
        """Inverse of :meth:`to_yaml_dict`; raises :class:`MetadataError` when malformed."""
        if not isinstance(node, Mapping):
            raise MetadataError("an offered QoS profile must be a mapping")
        try:
            return cls(
                history=str(node["history"]),
                depth=int(node["depth"]),
                reliability=str(node["reliability"]),
                durability=str(node["durability"]),
                deadline_ns=_duration_ns(node["deadline"], "deadline"),
                lifespan_ns=_duration_ns(node["lifespan"], "lifespan"),
                liveliness=str(node["liveliness"]),
                liveliness_lease_duration_ns=_duration_ns(
                    node["liveliness_lease_duration"], "liveliness_lease_duration"
                ),
                avoid_ros_namespace_conventions=bool(node["avoid_ros_namespace_conventions"]),
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise MetadataError(f"malformed offered QoS profile: {exc}") from exc


def dump_yaml(node: Any) -> str:
    """Block-style YAML with the keys in insertion order."""
    text: str = yaml.safe_dump(node, sort_keys=False, default_flow_style=False, width=1000)
    return text


def dump_qos_list(profiles: Sequence[OfferedQos]) -> str:
    """The ``offered_qos_profiles`` text of an MCAP channel (a YAML sequence of profiles)."""
    if not profiles:
        return ""
    return dump_yaml([p.to_yaml_dict() for p in profiles]).rstrip("\n")


def load_qos_list(text: str) -> list[OfferedQos]:
    """Profiles from an ``offered_qos_profiles`` text (empty text -> empty list)."""
    if not text.strip():
        return []
    try:
        node = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise MetadataError(f"offered_qos_profiles is not YAML: {exc}") from exc
    if not isinstance(node, list):
        raise MetadataError("offered_qos_profiles must be a YAML sequence")
    return [OfferedQos.from_yaml_dict(item) for item in node]


@dataclass(frozen=True)
class TopicRecord:
    """One recorded topic as metadata.yaml lists it.

    Attributes
    ----------
    name : str
        Topic name.
    type : str
        ``pkg/msg/Name``.
    offered_qos : tuple of OfferedQos
        Publishers' offered profiles at discovery.
    type_description_hash : str
        ``RIHS01_...`` or empty.
    message_count : int
        Messages recorded on the topic.
    """

    name: str
    type: str
    offered_qos: tuple[OfferedQos, ...] = ()
    type_description_hash: str = ""
    message_count: int = 0


@dataclass(frozen=True)
class BagInfo:
    """Everything metadata.yaml holds for a single-file bag.

    Attributes
    ----------
    relative_file_path : str
        The ``<name>_0.mcap`` file name.
    starting_time_ns : int
        Smallest log time [ns] (0 for an empty bag).
    duration_ns : int
        Largest minus smallest log time [ns].
    topics : tuple of TopicRecord
        Recorded topics in channel order.
    custom_data : dict of str to str
        Free key/value data (rosbag2 ``custom_data``).
    ros_distro : str
        Distribution name.
    """

    relative_file_path: str
    starting_time_ns: int
    duration_ns: int
    topics: tuple[TopicRecord, ...]
    custom_data: Mapping[str, str] = field(default_factory=dict)
    ros_distro: str = ROS_DISTRO

    @property
    def message_count(self) -> int:
        """Total message count over all topics."""
        return sum(t.message_count for t in self.topics)

    def to_yaml_dict(self) -> dict[str, Any]:
        """The ``rosbag2_bagfile_information`` mapping (without the wrapper key)."""
        topics = [
            {
                "topic_metadata": {
                    "name": t.name,
                    "type": t.type,
                    "serialization_format": "cdr",
                    "offered_qos_profiles": [q.to_yaml_dict() for q in t.offered_qos],
                    "type_description_hash": t.type_description_hash,
                },
                "message_count": t.message_count,
            }
            for t in self.topics
        ]
        return {
            "version": METADATA_VERSION,
            "storage_identifier": STORAGE_ID,
            "duration": {"nanoseconds": self.duration_ns},
            "starting_time": {"nanoseconds_since_epoch": self.starting_time_ns},
            "message_count": self.message_count,
            "topics_with_message_count": topics,
            "compression_format": "",
            "compression_mode": "",
            "relative_file_paths": [self.relative_file_path],
            "files": [
                {
                    "path": self.relative_file_path,
                    "starting_time": {"nanoseconds_since_epoch": self.starting_time_ns},
                    "duration": {"nanoseconds": self.duration_ns},
                    "message_count": self.message_count,
                }
            ],
            "custom_data": dict(self.custom_data) or None,
            "ros_distro": self.ros_distro,
        }


def metadata_yaml(info: BagInfo) -> str:
    """The full metadata.yaml text."""
    return dump_yaml({"rosbag2_bagfile_information": info.to_yaml_dict()})


def write_text_atomic(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file in the same dir and a rename."""
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        umask = os.umask(0)
        os.umask(umask)
        os.fchmod(fd, 0o666 & ~umask)
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write_metadata(bag_dir: Path, info: BagInfo) -> Path:
    """Write ``bag_dir/metadata.yaml`` atomically; returns its path."""
    path = Path(bag_dir) / METADATA_FILE
    write_text_atomic(path, metadata_yaml(info))
    return path
