"""metadata.yaml (v9) and offered-QoS YAML: round trips and what rosbags reads from them."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml
from rosbags.rosbag2.metadata import parse_qos

from tvsmc_ros.bag.metadata import (
    INFINITE_NS,
    BagInfo,
    MetadataError,
    OfferedQos,
    TopicRecord,
    dump_qos_list,
    load_qos_list,
    metadata_yaml,
    write_metadata,
)

QOS = OfferedQos(
    history="keep_last",
    depth=7,
    reliability="best_effort",
    durability="transient_local",
    deadline_ns=1_500_000_000,
    lifespan_ns=INFINITE_NS,
    liveliness="automatic",
    liveliness_lease_duration_ns=INFINITE_NS,
    avoid_ros_namespace_conventions=False,
)


def test_qos_yaml_round_trip_and_rosbags_parse() -> None:
    text = dump_qos_list([QOS, OfferedQos()])
    assert load_qos_list(text) == [QOS, OfferedQos()]
    first = yaml.safe_load(text)[0]
    assert list(first) == [
        "history",
        "depth",
        "reliability",
        "durability",
        "deadline",
        "lifespan",
        "liveliness",
        "liveliness_lease_duration",
        "avoid_ros_namespace_conventions",
    ]
    assert first["deadline"] == {"sec": 1, "nsec": 500_000_000}
    assert first["lifespan"] == {"sec": 9223372036, "nsec": 854775807}
    (q, _) = parse_qos(text)
    assert q.depth == 7
    assert q.reliability.name == "BEST_EFFORT"
    assert q.durability.name == "TRANSIENT_LOCAL"
    assert dump_qos_list([]) == ""
    assert load_qos_list("") == []


@pytest.mark.parametrize(
    "text", ["{a: 1}", "- {history: keep_last}", "[: bad", "- {history: keep_last, depth: x}"]
)
def test_bad_qos_text_is_refused(text: str) -> None:
    with pytest.raises(MetadataError):
        load_qos_list(text)


def test_metadata_document(tmp_path: Path) -> None:
    info = BagInfo(
        relative_file_path="run_0.mcap",
        starting_time_ns=1_000,
        duration_ns=500,
        topics=(
            TopicRecord("/a", "std_msgs/msg/Float64MultiArray", (QOS,), "RIHS01_x", 3),
            TopicRecord("/b", "sensor_msgs/msg/JointState", (), "", 4),
        ),
        custom_data={"scenario": "paper"},
    )
    path = write_metadata(tmp_path, info)
    assert [p.name for p in tmp_path.iterdir()] == ["metadata.yaml"]
    assert path.read_text() == metadata_yaml(info)
    doc = yaml.safe_load(path.read_text())["rosbag2_bagfile_information"]
    assert doc["version"] == 9
    assert doc["storage_identifier"] == "mcap"
    assert doc["duration"] == {"nanoseconds": 500}
    assert doc["starting_time"] == {"nanoseconds_since_epoch": 1_000}
    assert doc["message_count"] == 7
    assert doc["compression_format"] == "" and doc["compression_mode"] == ""
    assert doc["relative_file_paths"] == ["run_0.mcap"]
    assert doc["files"] == [
        {
            "path": "run_0.mcap",
            "starting_time": {"nanoseconds_since_epoch": 1_000},
            "duration": {"nanoseconds": 500},
            "message_count": 7,
        }
    ]
    assert doc["custom_data"] == {"scenario": "paper"}
    assert doc["ros_distro"] == "jazzy"
    t0 = doc["topics_with_message_count"][0]
    assert t0["message_count"] == 3
    assert t0["topic_metadata"]["name"] == "/a"
    assert t0["topic_metadata"]["serialization_format"] == "cdr"
    assert t0["topic_metadata"]["type_description_hash"] == "RIHS01_x"
    assert load_qos_list(yaml.safe_dump(t0["topic_metadata"]["offered_qos_profiles"])) == [QOS]
