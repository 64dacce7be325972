"""The analysis bench's synthetic bag is a valid rosbag2 MCAP recording (bench/bench_analysis.py).

The bench's ratios are only as good as its bag: these tests read a small one back with
independent readers (the mcap library, CRCs validated, and rosbags' CDR decoder) and check that
its chunks carry CRCs, as the recorder's and rosbag2's do (session 16 found them 0, "no CRC",
so the reader had skipped its check in every figure). Not a timing test.
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from types import ModuleType

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.records import Chunk
from mcap.stream_reader import StreamReader
from rosbags.typesys import Stores, get_typestore

from tvsmc_ros.bag.columns import JOINT_STATE, MULTI_ARRAY, TRAJECTORY, read_columns
from tvsmc_ros.bag.reader import BagError, open_bag

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def bench() -> ModuleType:
    spec = importlib.util.spec_from_file_location(
        "bench_analysis", REPO / "bench" / "bench_analysis.py"
    )
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules["bench_analysis"] = module
    spec.loader.exec_module(module)
    return module


def _bag(bench: ModuleType, folder: Path, compression: str) -> tuple[Path, dict[int, int]]:
    path = folder / "bench.mcap"
    counts = bench.generate(path, 0.05, 10, 20, compression)  # 3 s: 3000 samples, 300 windows
    return path, counts


@pytest.fixture(scope="module")
def zstd_bag(
    bench: ModuleType, tmp_path_factory: pytest.TempPathFactory
) -> tuple[Path, dict[int, int]]:
    """The bench's default bag (zstd chunks), read only by the tests that share it."""
    return _bag(bench, tmp_path_factory.mktemp("zstd"), "zstd")


def test_every_chunk_carries_its_crc_and_the_mcap_library_validates_it(
    bench: ModuleType, zstd_bag: tuple[Path, dict[int, int]]
) -> None:
    path, counts = zstd_bag
    with path.open("rb") as fh:
        chunks = [r for r in StreamReader(fh, emit_chunks=True).records if isinstance(r, Chunk)]
    assert chunks and all(c.uncompressed_crc != 0 for c in chunks)
    seen: dict[str, int] = {}
    with path.open("rb") as fh:
        for _schema, channel, _message in make_reader(fh, validate_crcs=True).iter_messages():
            seen[channel.topic] = seen.get(channel.topic, 0) + 1
    assert seen == {bench.TOPICS[ch][0]: n for ch, n in counts.items()}
    assert counts == {1: 3000, 2: 3000, 3: 3000, 4: 300}


def test_our_reader_checks_those_crcs(bench: ModuleType, tmp_path: Path) -> None:
    """A flipped byte in an uncompressed chunk's data is caught by the chunk CRC."""
    path, _counts = _bag(bench, tmp_path, "none")  # (this test changes its bag)
    with open_bag(path) as bag:  # intact: reads
        read_columns(bag, {"/joint_states": JOINT_STATE})
    data = bytearray(path.read_bytes())
    with path.open("rb") as fh:
        first = next(r for r in StreamReader(fh, emit_chunks=True).records if isinstance(r, Chunk))
    at = bytes(data).find(first.data[100:140]) + 20  # a byte inside the first chunk's records
    data[at] ^= 0x01
    path.write_bytes(bytes(data))
    with pytest.raises(BagError, match="CRC"), open_bag(path) as bag:
        read_columns(bag, {"/joint_states": JOINT_STATE})


def test_the_messages_decode_with_rosbags_as_our_reader_reads_them(
    bench: ModuleType, zstd_bag: tuple[Path, dict[int, int]]
) -> None:
    path, _counts = zstd_bag
    store = get_typestore(Stores.ROS2_JAZZY)
    raw: dict[str, list[bytes]] = {}
    with path.open("rb") as fh:
        for _schema, channel, message in make_reader(fh).iter_messages():
            raw.setdefault(channel.topic, []).append(message.data)
    with open_bag(path) as bag:
        cols = read_columns(bag, dict(bench.TOPICS.values()))  # every topic: topic -> type
    js = [store.deserialize_cdr(b, JOINT_STATE) for b in raw["/joint_states"]]
    got = cols["/joint_states"]
    np.testing.assert_array_equal(got.position, np.array([m.position for m in js]))
    np.testing.assert_array_equal(got.effort, np.array([m.effort for m in js]))
    stamps = [m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for m in js]
    np.testing.assert_array_equal(got.stamp_ns, stamps)
    for topic in ("/effort_controller/commands", "/tvsmc/diagnostics"):
        msgs = [store.deserialize_cdr(b, MULTI_ARRAY) for b in raw[topic]]
        np.testing.assert_array_equal(cols[topic].data, np.array([m.data for m in msgs]))
        labels = tuple(d.label for d in msgs[0].layout.dim if not d.label.startswith("stamp="))
        assert cols[topic].labels == labels
    windows = [store.deserialize_cdr(b, TRAJECTORY) for b in raw["/reference"]]
    assert len(windows) == 300 and all(len(w.points) == 20 for w in windows)
    ref = cols["/reference"]
    # each window keeps its points before the next window's stamp (TrajectoryColumns)
    first = windows[0]
    t0 = first.header.stamp.sec * 10**9 + first.header.stamp.nanosec
    np.testing.assert_array_equal(ref.positions[0], first.points[0].positions)
    assert ref.stamp_ns[0] == t0
