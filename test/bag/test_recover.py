"""recover(): killed, truncated and corrupted MCAP files (made by BagWriter) -> complete bags."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
import yaml
from mcap.exceptions import EndOfFile
from mcap.records import Chunk
from mcap.stream_reader import StreamReader
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore

from tvsmc_ros.bag.metadata import OfferedQos
from tvsmc_ros.bag.recover import RecoverError, recover
from tvsmc_ros.bag.writer import BagWriter

STORE = get_typestore(Stores.ROS2_JAZZY)
FA = "std_msgs/msg/Float64MultiArray"


def cmd(k: int) -> bytes:
    t = STORE.types
    layout = t["std_msgs/msg/MultiArrayLayout"](dim=[], data_offset=0)
    return bytes(STORE.serialize_cdr(t[FA](layout=layout, data=np.array([float(k)])), FA))


def killed_bag(tmp_path: Path, per_chunk: int = 50, chunks: int = 3) -> tuple[Path, list[int]]:
    """A bag dir holding what a SIGKILL leaves: ``chunks`` flushed chunks + an unflushed tail.

    Returns the dir and the file size after each flushed chunk.
    """
    live = tmp_path / "live"
    w = BagWriter(live, custom_data={"scenario": "x"})
    w.add_topic("/cmd", FA, [OfferedQos(durability="transient_local")])
    w.add_topic("/other", "rosgraph_msgs/msg/Clock")
    sizes = []
    k = 0
    for _ in range(chunks):
        for _ in range(per_chunk):
            w.write("/cmd", cmd(k), 1_000 + k, 500 + k, sequence=k)
            k += 1
        w.flush()
        sizes.append((live / "live_0.mcap").stat().st_size)
    for _ in range(7):
        w.write("/cmd", cmd(k), 1_000 + k)
        k += 1
    bag = tmp_path / "killed"
    bag.mkdir()
    shutil.copy(live / "live_0.mcap", bag / "killed_0.mcap")
    w.abort()
    return bag, sizes


def chunk_starts(mcap: Path) -> list[int]:
    """Byte offsets of the Chunk records of an MCAP file (read with the mcap library)."""
    starts = []
    with open(mcap, "rb") as fh:
        pos = 8
        try:
            for record in StreamReader(fh, emit_chunks=True).records:
                if isinstance(record, Chunk):
                    starts.append(pos)
                pos = fh.tell()
        except EndOfFile:
            pass
    return starts


#: a Chunk record's compressed data starts 53 bytes after its opcode (zstd compression string)
IN_CHUNK_DATA = 60


def read_cmds(bag: Path) -> list[tuple[float, int]]:
    with Reader(bag) as r:
        return [
            (float(STORE.deserialize_cdr(raw, c.msgtype).data[0]), t) for c, t, raw in r.messages()
        ]


def test_killed_bag_recovers_every_flushed_chunk(tmp_path: Path) -> None:
    bag, _ = killed_bag(tmp_path)
    out = tmp_path / "fixed"
    report = recover(bag, out)
    assert report.message_count == 150 and report.chunks == 3 and not report.complete
    assert report.counts == {"/cmd": 150, "/other": 0}
    assert read_cmds(out) == [(float(k), 1_000 + k) for k in range(150)]
    doc = yaml.safe_load((out / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert doc["message_count"] == 150
    assert doc["starting_time"]["nanoseconds_since_epoch"] == 1_000
    with Reader(out) as r:
        con = next(c for c in r.connections if c.topic == "/cmd")
        assert con.ext.offered_qos_profiles[0].durability.name == "TRANSIENT_LOCAL"
    assert sorted(p.name for p in bag.iterdir()) == ["killed_0.mcap"]


def test_in_place_recovery_and_complete_bag_round_trip(tmp_path: Path) -> None:
    bag, _ = killed_bag(tmp_path)
    report = recover(bag)
    assert report.output == bag and report.message_count == 150
    assert sorted(p.name for p in bag.iterdir()) == ["killed_0.mcap", "metadata.yaml"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["killed"]
    again = recover(bag, tmp_path / "again")
    assert again.complete and again.reason == "" and again.message_count == 150
    assert read_cmds(tmp_path / "again") == read_cmds(bag)


def test_truncated_mid_chunk_keeps_earlier_chunks(tmp_path: Path) -> None:
    bag, _ = killed_bag(tmp_path)
    mcap = bag / "killed_0.mcap"
    starts = chunk_starts(mcap)
    assert len(starts) == 3
    mcap.write_bytes(mcap.read_bytes()[: starts[1] + IN_CHUNK_DATA])
    report = recover(bag, tmp_path / "out")
    assert report.message_count == 50 and report.stopped_at is not None
    assert read_cmds(tmp_path / "out") == [(float(k), 1_000 + k) for k in range(50)]


def test_bit_flip_in_second_chunk_keeps_first(tmp_path: Path) -> None:
    bag, _ = killed_bag(tmp_path)
    mcap = bag / "killed_0.mcap"
    data = bytearray(mcap.read_bytes())
    data[chunk_starts(mcap)[1] + IN_CHUNK_DATA] ^= 0x10
    mcap.write_bytes(bytes(data))
    report = recover(bag, tmp_path / "out")
    assert report.message_count == 50
    assert report.reason


@pytest.mark.parametrize("case", ["empty", "not_mcap", "flip_first_chunk", "header_only"])
def test_hostile_inputs_change_nothing(tmp_path: Path, case: str) -> None:
    bag, _ = killed_bag(tmp_path)
    mcap = bag / "killed_0.mcap"
    data = bytearray(mcap.read_bytes())
    if case == "empty":
        data = bytearray()
    elif case == "not_mcap":
        data = bytearray(b"this is not an mcap file at all\n" * 10)
    elif case == "flip_first_chunk":
        data[chunk_starts(mcap)[0] + IN_CHUNK_DATA] ^= 0xFF
    else:
        data = data[:40]
    mcap.write_bytes(bytes(data))
    before = {p.name: p.read_bytes() for p in bag.iterdir()}
    with pytest.raises(RecoverError):
        recover(bag)
    with pytest.raises(RecoverError):
        recover(bag, tmp_path / "out")
    assert {p.name: p.read_bytes() for p in bag.iterdir()} == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["killed"]


def test_missing_inputs_and_existing_output(tmp_path: Path) -> None:
    with pytest.raises(RecoverError, match="does not exist"):
        recover(tmp_path / "nope")
    (tmp_path / "empty_dir").mkdir()
    with pytest.raises(RecoverError, match="no .mcap"):
        recover(tmp_path / "empty_dir")
    bag, _ = killed_bag(tmp_path)
    (tmp_path / "taken").mkdir()
    with pytest.raises(RecoverError, match="exists"):
        recover(bag, tmp_path / "taken")
    with pytest.raises(RecoverError, match="give --out"):
        recover(bag / "killed_0.mcap")
    assert list((tmp_path / "taken").iterdir()) == []
