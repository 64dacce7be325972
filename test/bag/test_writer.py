"""BagWriter output read back by independent readers (rosbags, mcap, mcap_ros2)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore

from tvsmc_ros.bag.metadata import OfferedQos, load_qos_list
from tvsmc_ros.bag.schemas import schema_text, type_hash
from tvsmc_ros.bag.writer import BagWriteError, BagWriter

STORE = get_typestore(Stores.ROS2_JAZZY)
JS = "sensor_msgs/msg/JointState"
FA = "std_msgs/msg/Float64MultiArray"


def joint_state(k: int) -> bytes:
    t = STORE.types
    msg = t[JS](
        header=t["std_msgs/msg/Header"](
            stamp=t["builtin_interfaces/msg/Time"](sec=k, nanosec=k * 10), frame_id=""
        ),
        name=["joint1", "joint2"],
        position=np.array([0.1 * k, -0.2 * k]),
        velocity=np.array([1.0, 2.0]),
        effort=np.array([0.0, float(k)]),
    )
    return bytes(STORE.serialize_cdr(msg, JS))


def multi_array(k: int, n: int = 2) -> bytes:
    t = STORE.types
    layout = t["std_msgs/msg/MultiArrayLayout"](
        dim=[t["std_msgs/msg/MultiArrayDimension"](label="joint", size=n, stride=n)],
        data_offset=0,
    )
    msg = t[FA](layout=layout, data=np.arange(n, dtype=np.float64) + k)
    return bytes(STORE.serialize_cdr(msg, FA))


def write_bag(path: Path, n: int, **kwargs: object) -> list[tuple[str, bytes, int, int]]:
    written = []
    qos = (OfferedQos(depth=5), OfferedQos(reliability="best_effort"))
    with BagWriter(path, **kwargs) as w:  # type: ignore[arg-type]
        w.add_topic("/joint_states", JS, qos[:1])
        w.add_topic("/cmd", FA, qos)
        for k in range(n):
            for topic, data in (("/joint_states", joint_state(k)), ("/cmd", multi_array(k))):
                log, pub = 1_000_000 + 2 * k, 999_000 + k
                w.write(topic, data, log, pub)
                written.append((topic, data, log, pub))
    return written


def test_rosbags_reads_exact_bytes_and_metadata(tmp_path: Path) -> None:
    bag = tmp_path / "run1"
    written = write_bag(bag, 200, chunk_size=4096)
    assert sorted(p.name for p in bag.iterdir()) == ["metadata.yaml", "run1_0.mcap"]
    with Reader(bag) as r:
        assert r.message_count == 400
        got = [(c.topic, bytes(raw), t) for c, t, raw in r.messages()]
        types = {c.topic: c.msgtype for c in r.connections}
        qos = {c.topic: c.ext.offered_qos_profiles for c in r.connections}
    assert types == {"/joint_states": JS, "/cmd": FA}
    assert len(qos["/cmd"]) == 2 and qos["/joint_states"][0].depth == 5
    assert sorted(got, key=lambda x: (x[2], x[0])) == sorted(
        ((tp, d, lg) for tp, d, lg, _ in written), key=lambda x: (x[2], x[0])
    )
    last_cmd = max((g for g in got if g[0] == "/cmd"), key=lambda g: g[2])
    assert STORE.deserialize_cdr(last_cmd[1], FA).data.tolist() == [199.0, 200.0]
    doc = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert doc["message_count"] == 400
    assert doc["starting_time"]["nanoseconds_since_epoch"] == 1_000_000
    assert doc["duration"]["nanoseconds"] == 2 * 199
    topics = doc["topics_with_message_count"]
    counts = {t["topic_metadata"]["name"]: t["message_count"] for t in topics}
    assert counts == {"/joint_states": 200, "/cmd": 200}
    hashes = {
        t["topic_metadata"]["name"]: t["topic_metadata"]["type_description_hash"]
        for t in doc["topics_with_message_count"]
    }
    assert hashes["/joint_states"] == type_hash(JS)


def test_mcap_layout_summary_and_indexes(tmp_path: Path) -> None:
    bag = tmp_path / "run2"
    written = write_bag(bag, 300, chunk_size=2048)
    with open(bag / "run2_0.mcap", "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        header = reader.get_header()
        summary = reader.get_summary()
        assert summary is not None
        assert header.profile == "ros2"
        assert header.library
        stats = summary.statistics
        assert stats is not None and stats.message_count == 600
        assert stats.message_start_time == 1_000_000
        assert stats.message_end_time == 1_000_000 + 2 * 299
        assert len(summary.chunk_indexes) > 1
        assert all(ci.compression == "zstd" for ci in summary.chunk_indexes)
        assert all(ci.message_index_offsets for ci in summary.chunk_indexes)
        schemas = {s.name: s for s in summary.schemas.values()}
        assert set(schemas) == {JS, FA}
        assert all(s.encoding == "ros2msg" for s in schemas.values())
        assert schemas[JS].data.decode() == schema_text(JS)
        for ch in summary.channels.values():
            assert ch.message_encoding == "cdr"
            assert set(ch.metadata) == {"offered_qos_profiles", "topic_type_hash"}
            assert ch.metadata["topic_type_hash"].startswith("RIHS01_")
            assert load_qos_list(ch.metadata["offered_qos_profiles"])
        meta = list(reader.iter_metadata())
        assert [m.name for m in meta] == ["rosbag2"]
        assert "serialized_metadata" in meta[0].metadata
        decoded = list(reader.iter_decoded_messages(log_time_order=True))
    assert len(decoded) == 600
    js = [m for _, ch, _, m in decoded if ch.topic == "/joint_states"]
    assert [round(m.position[0], 9) for m in js] == [round(0.1 * k, 9) for k in range(300)]
    assert {(msg.log_time, msg.publish_time) for _, _, msg, _ in decoded} == {
        (lg, pb) for _, _, lg, pb in written
    }


def test_refuses_existing_dir_and_bad_input(tmp_path: Path) -> None:
    bag = tmp_path / "b"
    bag.mkdir()
    (bag / "keep.txt").write_text("x")
    with pytest.raises(BagWriteError, match="exists"):
        BagWriter(bag)
    assert [p.name for p in bag.iterdir()] == ["keep.txt"]
    with pytest.raises(BagWriteError, match="parent directory"):
        BagWriter(tmp_path / "missing" / "b")
    with pytest.raises(BagWriteError, match="compression"):
        BagWriter(tmp_path / "c", compression="lz5")
    with BagWriter(tmp_path / "d") as w:
        with pytest.raises(BagWriteError, match="unknown topic"):
            w.write("/nope", b"", 1)
        w.add_topic("/a", JS)
        w.add_topic("/a", JS)
        with pytest.raises(BagWriteError, match="already recorded"):
            w.add_topic("/a", FA)
    with pytest.raises(BagWriteError, match="closed"):
        w.write("/a", b"", 1)


def test_overwrite_replaces_only_at_close_and_abort_keeps_old(tmp_path: Path) -> None:
    bag = tmp_path / "run"
    write_bag(bag, 3)
    before = (bag / "run_0.mcap").read_bytes()
    w = BagWriter(bag, overwrite=True)
    w.add_topic("/cmd", FA)
    w.write("/cmd", multi_array(1), 5)
    assert (bag / "run_0.mcap").read_bytes() == before
    w.abort()
    assert (bag / "run_0.mcap").read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]
    with BagWriter(bag, overwrite=True) as w:
        w.add_topic("/cmd", FA)
        w.write("/cmd", multi_array(1), 5)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]
    with Reader(bag) as r:
        assert r.message_count == 1


def test_exception_in_block_leaves_nothing(tmp_path: Path) -> None:
    with pytest.raises(RuntimeError), BagWriter(tmp_path / "x") as w:
        w.add_topic("/cmd", FA)
        raise RuntimeError("boom")
    assert not (tmp_path / "x").exists()


def test_empty_bag_is_valid(tmp_path: Path) -> None:
    with BagWriter(tmp_path / "e"):
        pass
    with Reader(tmp_path / "e") as r:
        assert r.message_count == 0
