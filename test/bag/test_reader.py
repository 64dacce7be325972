"""Bag reader vs rosbags and mcap on bags that rosbags and mcap_ros2 wrote (bag.reader)."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
from bag_factory import (
    experiment_messages,
    make_experiment,
    write_mcap_ros2_file,
    write_rosbags_bag,
)
from mcap.reader import make_reader
from rosbags.rosbag2 import Reader as RosbagsReader

from tvsmc_ros.bag.columns import JOINT_STATE, MULTI_ARRAY, read_columns
from tvsmc_ros.bag.reader import BagError, open_bag

TOPICS = ("/reference", "/joint_states", "/effort_controller/commands", "/tvsmc/diagnostics")


@pytest.fixture(scope="module")
def bags(tmp_path_factory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("bags")
    exp = make_experiment(steps=120)
    msgs = experiment_messages(exp, with_clock=True)
    out = {
        "rosbags_zstd": write_rosbags_bag(root / "rb_zstd", msgs),
        "rosbags_plain": write_rosbags_bag(root / "rb_plain", msgs, compressed=False),
        "mcap_ros2": write_mcap_ros2_file(root / "m2.mcap", msgs, chunk_size=8 * 1024),
    }
    out["_msgs"] = msgs  # type: ignore[assignment]
    return out


@pytest.mark.parametrize("kind", ["rosbags_zstd", "rosbags_plain", "mcap_ros2"])
def test_topics_types_counts(bags, kind) -> None:
    with open_bag(bags[kind]) as bag:
        topics = bag.topics()
    assert topics["/joint_states"].type == "sensor_msgs/msg/JointState"
    assert topics["/joint_states"].count == 120
    assert topics["/reference"].count == 12
    assert topics["/clock"].type == "rosgraph_msgs/msg/Clock"
    assert {t.encoding for t in topics.values()} == {"cdr"}


@pytest.mark.parametrize("kind", ["rosbags_zstd", "rosbags_plain"])
def test_raw_messages_equal_rosbags_reader(bags, kind) -> None:
    with RosbagsReader(bags[kind]) as rd:
        expect = [(c.topic, t, bytes(d)) for c, t, d in rd.messages()]
    with open_bag(bags[kind]) as bag:
        got = [(m.topic, m.log_time, m.data) for m in bag.messages()]
    assert got == expect


def test_raw_messages_equal_mcap_reader_in_log_time_order(bags) -> None:
    with bags["mcap_ros2"].open("rb") as fh:
        rd = make_reader(fh)
        expect = [
            (ch.topic, m.log_time, m.publish_time, bytes(m.data))
            for _s, ch, m in rd.iter_messages(log_time_order=True)
        ]
    with open_bag(bags["mcap_ros2"]) as bag:
        got = [(m.topic, m.log_time, m.publish_time, m.data) for m in bag.messages()]
    assert got == expect
    assert all(a[1] <= b[1] for a, b in zip(got, got[1:], strict=False))


def test_topic_selection_and_chunks(bags) -> None:
    with open_bag(bags["mcap_ros2"]) as bag:
        only = list(bag.messages(["/joint_states"]))
        spans = [c.spans["/joint_states"].start.size for c in bag.chunks(["/joint_states"])]
    assert {m.topic for m in only} == {"/joint_states"}
    assert len(only) == sum(spans) == 120
    assert len(spans) > 3  # small chunks: several of them


def test_directory_without_metadata_falls_back_to_mcap_files(bags, tmp_path) -> None:
    d = tmp_path / "nometa"
    shutil.copytree(bags["rosbags_zstd"], d)
    (d / "metadata.yaml").unlink()
    with open_bag(d) as bag, open_bag(bags["rosbags_zstd"]) as ref:
        assert bag.topics() == ref.topics()
        assert [m.data for m in bag.messages()] == [m.data for m in ref.messages()]


def test_bare_mcap_file_of_a_rosbag2_directory(bags) -> None:
    f = next(bags["rosbags_zstd"].glob("*.mcap"))
    with open_bag(f) as bag:
        assert bag.topics()["/tvsmc/diagnostics"].count == 120


def test_unchunked_mcap_file(tmp_path) -> None:
    from mcap.writer import Writer as McapWriter

    f = tmp_path / "flat.mcap"
    with f.open("wb") as fh:
        w = McapWriter(fh, use_chunking=False)
        w.start("ros2", "test")
        sid = w.register_schema(
            "rosgraph_msgs/msg/Clock", "ros2msg", b"builtin_interfaces/Time clock"
        )
        cid = w.register_channel("/clock", "cdr", sid)
        for k in (3, 1, 2):
            w.add_message(cid, log_time=k, publish_time=k, data=bytes([0, 1, 0, 0]) + bytes(8))
        w.finish()
    with open_bag(f) as bag:
        assert bag.topics()["/clock"].count == 3
        assert [m.log_time for m in bag.messages()] == [1, 2, 3]
        assert sum(c.spans["/clock"].start.size for c in bag.chunks()) == 3


def test_columns_equal_on_both_writers(bags) -> None:
    out = []
    for kind in ("rosbags_zstd", "mcap_ros2"):
        with open_bag(bags[kind]) as bag:
            cols = read_columns(
                bag, {"/joint_states": JOINT_STATE, "/tvsmc/diagnostics": MULTI_ARRAY}
            )
        out.append(cols)
    a, b = out
    assert np.array_equal(a["/joint_states"].position, b["/joint_states"].position)
    assert np.array_equal(a["/tvsmc/diagnostics"].data, b["/tvsmc/diagnostics"].data)


# -- hostile inputs -----------------------------------------------------------------------------


def _one_line_error(path: Path, match: str) -> None:
    with pytest.raises(BagError, match=match) as info, open_bag(path) as bag:
        bag.topics()
        for _ in bag.messages():
            pass
    assert "\n" not in str(info.value)


def test_empty_and_non_mcap_files(tmp_path) -> None:
    empty = tmp_path / "empty.mcap"
    empty.write_bytes(b"")
    _one_line_error(empty, "empty")
    text = tmp_path / "text.mcap"
    text.write_text("hello, this is not a bag\n" * 10)
    _one_line_error(text, "not an MCAP")


@pytest.mark.parametrize("fraction", [0.001, 0.1, 0.5, 0.9, 0.999])
def test_truncated_files(bags, tmp_path, fraction) -> None:
    data = bags["mcap_ros2"].read_bytes()
    f = tmp_path / "cut.mcap"
    f.write_bytes(data[: max(1, int(len(data) * fraction))])
    _one_line_error(f, "truncated|not an MCAP")


def test_missing_paths(tmp_path, bags) -> None:
    _one_line_error(tmp_path / "nothing", "no such bag")
    d = tmp_path / "gone"
    shutil.copytree(bags["rosbags_zstd"], d)
    for f in d.glob("*.mcap"):
        f.unlink()
    _one_line_error(d, "missing")
    e = tmp_path / "emptydir"
    e.mkdir()
    _one_line_error(e, "no .mcap")


@pytest.mark.parametrize("where", [0.1, 0.5, 0.9])
def test_bit_flip_in_crc_protected_chunk(bags, tmp_path, where) -> None:
    from tvsmc_ros.bag.reader import _McapFile

    src = bags["mcap_ros2"]
    mf = _McapFile(src)
    ref = mf.chunks[1]
    mf.close()
    data = bytearray(src.read_bytes())
    data[ref.data_offset + int(ref.data_len * where)] ^= 0x10
    f = tmp_path / "flip.mcap"
    f.write_bytes(bytes(data))
    _one_line_error(f, "corrupt|CRC")


def test_bit_flip_in_a_record_length(bags, tmp_path) -> None:
    from tvsmc_ros.bag.reader import _McapFile

    src = bags["mcap_ros2"]
    mf = _McapFile(src)
    ref = mf.chunks[0]
    mf.close()
    data = bytearray(src.read_bytes())
    data[ref.offset + 8] ^= 0x40  # high byte of the chunk record's u64 length
    f = tmp_path / "flip.mcap"
    f.write_bytes(bytes(data))
    _one_line_error(f, "runs past|inconsistent")


def test_wrong_schema_for_a_topic(tmp_path) -> None:
    from bag_factory import F64MA, multi_array

    msgs = [("/joint_states", F64MA, 1, multi_array([("x", 1, 1)], [1.0]))]
    bag_dir = write_rosbags_bag(tmp_path / "wrong", msgs)
    with open_bag(bag_dir) as bag, pytest.raises(BagError, match="expected sensor_msgs"):
        read_columns(bag, {"/joint_states": JOINT_STATE})
