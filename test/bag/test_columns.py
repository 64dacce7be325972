"""Column decoder vs rosbags' CDR deserializer on the same bytes (tvsmc_ros.bag.columns)."""

from __future__ import annotations

import numpy as np
import pytest
from bag_factory import CLK, F64MA, JS, JT, TS, clock, joint_state, multi_array, trajectory
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from tvsmc_ros.bag.columns import (
    JOINT_STATE,
    MULTI_ARRAY,
    TRAJECTORY,
    _ClockSink,
    _JointStateSink,
    _MultiArraySink,
    _TrajectorySink,
    decode_message,
    decode_spans,
)
from tvsmc_ros.bag.reader import BagError, MessageSpans

NS = 1_000_000_000
SETTINGS = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
ascii_text = st.text(alphabet=st.characters(min_codepoint=32, max_codepoint=126), max_size=8)
stamps = st.integers(min_value=0, max_value=2**31 * NS - 1)
finite = st.floats(allow_nan=False, allow_infinity=False, width=64)


def _chunk(blobs: list[bytes], gaps: list[int]) -> tuple[np.ndarray, MessageSpans]:
    """Messages laid into one buffer at arbitrary (unaligned) offsets, like a chunk."""
    parts, starts, pos = [], [], 0
    for blob, gap in zip(blobs, gaps, strict=True):
        parts.append(b"\xa5" * gap)
        pos += gap
        starts.append(pos)
        parts.append(blob)
        pos += len(blob)
    buf = np.frombuffer(b"".join(parts) + b"\x00" * 8, dtype=np.uint8)
    n = len(blobs)
    spans = MessageSpans(
        np.asarray(starts, dtype=np.int64),
        np.asarray([len(b) for b in blobs], dtype=np.int64),
        np.arange(n, dtype=np.int64),
        np.arange(n, dtype=np.int64),
    )
    return buf, spans


@st.composite
def joint_state_batches(draw):
    n = draw(st.integers(1, 7))
    names = draw(st.lists(ascii_text, min_size=n, max_size=n))
    frame = draw(ascii_text)
    count = draw(st.integers(1, 12))
    msgs = []
    for k in range(count):
        # some messages take another frame id length: a second layout in the same chunk
        fr = frame if draw(st.integers(0, 3)) else draw(ascii_text)
        empty_vel = draw(st.booleans()) and k % 5 == 4
        vals = draw(st.lists(finite, min_size=3 * n, max_size=3 * n))
        vel = [] if empty_vel else vals[n : 2 * n]
        msgs.append(joint_state(draw(stamps), names, vals[:n], vel, vals[2 * n :], frame=fr))
    little = draw(st.booleans())
    gaps = draw(st.lists(st.integers(0, 9), min_size=count, max_size=count))
    return names, msgs, gaps, little


@SETTINGS
@given(joint_state_batches())
def test_joint_state_columns_equal_rosbags(batch) -> None:
    names, msgs, gaps, little = batch
    blobs = [bytes(TS.serialize_cdr(m, JS, little_endian=little)) for m in msgs]
    buf, spans = _chunk(blobs, gaps)
    sink = _JointStateSink("/joint_states")
    decode_spans(JOINT_STATE, buf, spans, "test", sink)
    cols = sink.finish()
    ref = [TS.deserialize_cdr(b, JS) for b in blobs]
    stamps_ref = np.array([r.header.stamp.sec * NS + r.header.stamp.nanosec for r in ref])
    # columns are sorted by stamp, first of equal stamps kept
    order = sorted(range(len(ref)), key=lambda i: (stamps_ref[i], i))
    first = [i for j, i in enumerate(order) if j == 0 or stamps_ref[i] != stamps_ref[order[j - 1]]]
    assert cols.names == tuple(names)
    assert np.array_equal(cols.stamp_ns, stamps_ref[first])
    for k, i in enumerate(first):
        assert np.array_equal(cols.position[k], ref[i].position)
        assert np.array_equal(cols.effort[k], ref[i].effort)
        if ref[i].velocity.size:
            assert np.array_equal(cols.velocity[k], ref[i].velocity)
        else:
            assert np.all(np.isnan(cols.velocity[k]))


@SETTINGS
@given(
    st.lists(ascii_text.filter(lambda s: not s.startswith("stamp=")), min_size=0, max_size=3),
    st.lists(st.tuples(stamps, st.lists(finite, min_size=0, max_size=9)), min_size=1, max_size=10),
    st.integers(0, 4),
    st.booleans(),
)
def test_multi_array_columns_equal_rosbags(labels, rows, stamp_pos, little) -> None:
    size = len(rows[0][1])
    blobs, expect = [], []
    for t_ns, data in rows:
        data = (data + [0.5] * size)[:size]
        dims = [(lab, size, size) for lab in labels]
        label = f"stamp={t_ns // NS}.{t_ns % NS:09d}"
        dims.insert(min(stamp_pos, len(dims)), (label, 1, 1))
        blob = bytes(TS.serialize_cdr(multi_array(dims, data), F64MA, little_endian=little))
        blobs.append(blob)
        expect.append((t_ns, TS.deserialize_cdr(blob, F64MA)))
    buf, spans = _chunk(blobs, [3] * len(blobs))
    sink = _MultiArraySink("/x", lambda _labels: None)
    decode_spans(MULTI_ARRAY, buf, spans, "test", sink)
    cols = sink.finish()
    assert cols.labels == tuple(labels)
    seen: dict[int, object] = {}
    for t_ns, msg in expect:
        seen.setdefault(t_ns, msg)
    assert cols.stamp_ns.tolist() == sorted(seen)
    for k, t_ns in enumerate(sorted(seen)):
        assert np.array_equal(cols.data[k], seen[t_ns].data)
        labs = tuple(d.label for d in seen[t_ns].layout.dim if not d.label.startswith("stamp="))
        assert labs == cols.labels


@SETTINGS
@given(
    n=st.integers(1, 7),
    m=st.integers(1, 6),
    count=st.integers(1, 6),
    frame=ascii_text,
    data=st.data(),
)
def test_trajectory_points_equal_rosbags(n, m, count, frame, data) -> None:
    h = 1_000_000
    heads = sorted(set(data.draw(st.lists(st.integers(0, 50), min_size=count, max_size=count))))
    blobs, windows = [], []
    for head in heads:
        pts = []
        for i in range(m):
            vals = data.draw(st.lists(finite, min_size=3 * n, max_size=3 * n))
            pts.append((i * h, vals[:n], vals[n : 2 * n], vals[2 * n :]))
        msg = trajectory(head * h, [f"j{i}" for i in range(n)], pts)
        blob = bytes(TS.serialize_cdr(msg, JT))
        blobs.append(blob)
        windows.append(TS.deserialize_cdr(blob, JT))
    buf, spans = _chunk(blobs, [1] * len(blobs))
    sink = _TrajectorySink("/reference")
    decode_spans(TRAJECTORY, buf, spans, "test", sink)
    cols = sink.finish()
    expect_t, expect_p = [], []
    for w, win in enumerate(windows):
        start = win.header.stamp.sec * NS + win.header.stamp.nanosec
        nxt = heads[w + 1] * h if w + 1 < len(heads) else None
        for p in win.points:
            t = start + p.time_from_start.sec * NS + p.time_from_start.nanosec
            if nxt is None or t < nxt:
                expect_t.append(t)
                expect_p.append(p.positions)
    assert cols.stamp_ns.tolist() == expect_t
    assert np.array_equal(cols.positions, np.array(expect_p).reshape(-1, n))


@SETTINGS
@given(n=st.integers(1, 4), m=st.integers(1, 5), count=st.integers(1, 4), data=st.data())
def test_trajectory_points_with_empty_fields_equal_rosbags(n, m, count, data) -> None:
    """Points that leave velocities or accelerations empty (in every point, in some, or in
    none): the field is NaN where empty, else rosbags' values; windows as many as drawn,
    several in one batch (the reader hands uniformly filled fields over as one block)."""
    h = 1_000_000
    empty = {  # per field: which points leave it empty
        f: data.draw(st.sampled_from(["none", "all", "some"])) for f in ("vel", "acc")
    }
    gone = {f: data.draw(st.lists(st.booleans(), min_size=m, max_size=m)) for f in empty}
    blobs, windows = [], []
    for head in range(count):
        pts = []
        for i in range(m):
            vals = data.draw(st.lists(finite, min_size=3 * n, max_size=3 * n))
            fields = [vals[:n], vals[n : 2 * n], vals[2 * n :]]
            for k, f in ((1, "vel"), (2, "acc")):
                if empty[f] == "all" or (empty[f] == "some" and gone[f][i]):
                    fields[k] = []
            pts.append((i * h, *fields))
        msg = trajectory(head * m * h, [f"j{i}" for i in range(n)], pts)
        blobs.append(bytes(TS.serialize_cdr(msg, JT)))
        windows.append(TS.deserialize_cdr(blobs[-1], JT))
    buf, spans = _chunk(blobs, [3] * len(blobs))
    sink = _TrajectorySink("/reference")
    decode_spans(TRAJECTORY, buf, spans, "test", sink)
    cols = sink.finish()
    nan = [np.nan] * n
    expect = {
        "positions": [list(p.positions) for w in windows for p in w.points],
        "velocities": [list(p.velocities) or nan for w in windows for p in w.points],
        "accelerations": [list(p.accelerations) or nan for w in windows for p in w.points],
    }
    assert cols.stamp_ns.tolist() == [k * h for k in range(count * m)]
    for f, rows in expect.items():
        got = getattr(cols, f)
        assert np.array_equal(got, np.array(rows).reshape(-1, n), equal_nan=True), f


def test_clock_and_per_message_decoder_equal_rosbags() -> None:
    blobs = [bytes(TS.serialize_cdr(clock(t), CLK)) for t in (5 * NS + 7, 3, 2**31 * NS - 1)]
    buf, spans = _chunk(blobs, [0, 5, 2])
    sink = _ClockSink("/clock")
    decode_spans("rosgraph_msgs/msg/Clock", buf, spans, "test", sink)
    assert sink.finish().stamp_ns.tolist() == [3, 5 * NS + 7, 2**31 * NS - 1]
    msg = joint_state(12 * NS + 34, ["a", "bb"], [1.0, 2.0], [3.0, 4.0], [5.0, 6.0], frame="w")
    t = decode_message(JOINT_STATE, bytes(TS.serialize_cdr(msg, JS)))
    assert t.meta == (("a", "bb"), (2, 2, 2))
    assert np.array_equal(t.values["effort"][0], [5.0, 6.0])


@pytest.mark.parametrize("cut", [0, 3, 4, 11, 20, 33])
def test_truncated_message_raises_bag_error(cut) -> None:
    msg = joint_state(1, ["joint1", "joint2"], [1.0, 2.0], [3.0, 4.0], [5.0, 6.0])
    blob = bytes(TS.serialize_cdr(msg, JS))[:cut]
    with pytest.raises(BagError, match="CDR|truncated|corrupt"):
        decode_message(JOINT_STATE, blob)


def test_joint_name_change_is_refused() -> None:
    blobs = [
        bytes(TS.serialize_cdr(joint_state(k, [nm], [0.0], [0.0], [0.0]), JS))
        for k, nm in enumerate(["a", "b"])
    ]
    buf, spans = _chunk(blobs, [0, 0])
    sink = _JointStateSink("/joint_states")
    with pytest.raises(BagError, match="joint names changed"):
        decode_spans(JOINT_STATE, buf, spans, "test", sink)


@pytest.mark.parametrize("bad", ["stamp=1x.000000001", "stamp=12/000000001", "stamp=12.00000000:"])
def test_a_non_digit_in_a_stamp_label_is_not_taken_for_one(bad: str) -> None:
    """Messages of one length whose stamp label differs from the template's in one byte
    ('/' and ':' are the bytes next to the digits): the odd one is decoded on its own, and its
    label is then no stamp, so the layout has changed."""
    labels = ["stamp=12.000000001", "stamp=13.000000002", bad, "stamp=14.000000003"]
    blobs = [
        bytes(TS.serialize_cdr(multi_array([(lab, 1, 1), ("fields=a,b", 2, 2)], [k, k]), F64MA))
        for k, lab in enumerate(labels)
    ]
    buf, spans = _chunk(blobs, [0] * len(blobs))
    assert len(set(spans.length.tolist())) == 1
    sink = _MultiArraySink("/x", lambda _labels: None, 0)
    with pytest.raises(BagError, match="layout changed"):
        decode_spans(MULTI_ARRAY, buf, spans, "test", sink)
    good = _MultiArraySink("/x", lambda _labels: None, 0)
    keep = [0, 1, 3]
    buf, spans = _chunk([blobs[k] for k in keep], [0] * len(keep))
    decode_spans(MULTI_ARRAY, buf, spans, "test", good)
    cols = good.finish()
    assert cols.stamp_ns.tolist() == [12 * NS + 1, 13 * NS + 2, 14 * NS + 3]
    assert cols.data.tolist() == [[0.0, 0.0], [1.0, 1.0], [3.0, 3.0]]


def test_trajectory_without_points_keeps_nothing() -> None:
    blobs = [bytes(TS.serialize_cdr(trajectory(k * 1000, ["a"], []), JT)) for k in range(3)]
    buf, spans = _chunk(blobs, [0, 1, 2])
    sink = _TrajectorySink("/reference")
    decode_spans(TRAJECTORY, buf, spans, "test", sink)
    cols = sink.finish()
    assert cols.stamp_ns.size == 0 and cols.window_stamp_ns.tolist() == [0, 1000, 2000]


# -- serial and parallel reading of whole bags ---------------------------------------------------

import os  # noqa: E402
from pathlib import Path  # noqa: E402

from bag_factory import (  # noqa: E402
    experiment_messages,
    make_experiment,
    write_mcap_ros2_file,
)

import tvsmc_ros.bag.columns as columns_mod  # noqa: E402
from tvsmc_ros.bag.columns import CLOCK, read_columns  # noqa: E402
from tvsmc_ros.bag.reader import open_bag  # noqa: E402

WANTED = {
    "/joint_states": JOINT_STATE,
    "/tvsmc/diagnostics": MULTI_ARRAY,
    "/effort_controller/commands": MULTI_ARRAY,
    "/reference": TRAJECTORY,
    "/clock": CLOCK,
}
_ORIGINAL_WORK = columns_mod._work


@pytest.fixture(scope="module")
def many_chunks(tmp_path_factory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("many")
    msgs = experiment_messages(make_experiment(steps=400), with_clock=True, window=7)
    return {"mcap_ros2": write_mcap_ros2_file(root / "m2.mcap", msgs, chunk_size=4096)}


def _read(path: Path, workers: int, keep=None):
    with open_bag(path) as bag:
        return read_columns(bag, WANTED, keep=keep, workers=workers)


def _assert_identical(a, b) -> None:
    assert a.keys() == b.keys()
    for topic in a:
        va, vb = vars(a[topic]), vars(b[topic])
        assert va.keys() == vb.keys()
        for name, x in va.items():
            y = vb[name]
            if isinstance(x, np.ndarray):
                assert x.dtype == y.dtype and x.shape == y.shape, (topic, name)
                assert x.strides == y.strides, (topic, name)  # layout too: results downstream
                assert x.tobytes() == y.tobytes(), (topic, name)  # bit for bit, NaN included
            else:
                assert x == y, (topic, name)


def _dying_work(i: int, slot: int):
    if i == 3:
        os._exit(3)  # a worker killed mid-run: the pool breaks
    return _ORIGINAL_WORK(i, slot)


@pytest.fixture
def small_batches(monkeypatch):
    monkeypatch.setattr(columns_mod, "BATCH_BYTES", 8192)


@pytest.fixture(params=["default", "every_array", "tiny_slabs"])
def slab_use(request, monkeypatch):
    """How the workers' arrays travel: as the reader sets it; every array through a slab;
    slabs so small that most arrays go through the pipe, some through the slab."""
    from tvsmc_ros.bag import slabs

    if request.param == "every_array":
        monkeypatch.setattr(slabs, "MIN_BYTES", 0)
    elif request.param == "tiny_slabs":
        monkeypatch.setattr(slabs, "MIN_BYTES", 1)
        monkeypatch.setattr(columns_mod, "SLAB_MIN_BYTES", 600)
        monkeypatch.setattr(columns_mod, "SLAB_MAX_BYTES", 600)
    seen = {"slab": 0, "pipe": 0}
    original = slabs.Slabs.unpack

    def count(self, slot, obj, *, copy):  # the parent's side: what came which way
        def leaf(x):
            if isinstance(x, slabs.SlabRef):
                seen["slab"] += 1
            elif isinstance(x, np.ndarray):
                seen["pipe"] += 1
            return x

        slabs._walk(obj, leaf)
        return original(self, slot, obj, copy=copy)

    monkeypatch.setattr(slabs.Slabs, "unpack", count)
    yield request.param, seen
    if request.param != "default":  # small test bags: the default may send all by pipe
        assert seen["slab"] > 0
    if request.param == "every_array":
        assert seen["pipe"] == 0
    if request.param == "tiny_slabs":
        assert seen["pipe"] > 0


@pytest.mark.parametrize("kind", ["mcap_ros2"])
def test_parallel_equals_serial_bit_for_bit(many_chunks, small_batches, slab_use, kind) -> None:
    def keep(labels):
        return slice(0, 4) if any(lab.startswith("fields=") for lab in labels) else None

    serial = _read(many_chunks[kind], workers=0, keep={"/tvsmc/diagnostics": keep})
    with open_bag(many_chunks[kind]) as bag:
        units = columns_mod._units(bag, list(WANTED), columns_mod.BATCH_BYTES)
    assert sum(u[1] is not None for u in units) >= 4  # several batches for the workers
    parallel = _read(many_chunks[kind], workers=2, keep={"/tvsmc/diagnostics": keep})
    _assert_identical(serial, parallel)
    assert serial["/joint_states"].stamp_ns.size == 400
    assert serial["/tvsmc/diagnostics"].data.shape == (400, 4)
    # selected columns come in Fortran order, all columns otherwise in C order (as before)
    assert serial["/tvsmc/diagnostics"].data.flags["F_CONTIGUOUS"]
    assert _read(many_chunks[kind], workers=0)["/tvsmc/diagnostics"].data.flags["C_CONTIGUOUS"]


def test_parallel_is_automatic_only_on_large_bags(many_chunks, monkeypatch) -> None:
    monkeypatch.delenv("TVSMC_BAG_WORKERS", raising=False)
    with open_bag(many_chunks["mcap_ros2"]) as bag:
        job = columns_mod._Job(bag, WANTED, {}, columns_mod._units(bag, list(WANTED), 8192))
        assert columns_mod._worker_count(None, job) == 0  # small bag: serial
        assert columns_mod._worker_count(1, job) == 0
        monkeypatch.setenv("TVSMC_BAG_WORKERS", "2")
        assert columns_mod._worker_count(None, job) == 2  # forced by the environment
        monkeypatch.setenv("TVSMC_BAG_WORKERS", "0")
        monkeypatch.setattr(columns_mod, "PARALLEL_MIN_BYTES", 1)
        assert columns_mod._worker_count(None, job) == 0  # refused by the environment
        monkeypatch.delenv("TVSMC_BAG_WORKERS")
        monkeypatch.setattr(columns_mod.os, "sched_getaffinity", lambda _pid: {0, 1}, raising=False)
        assert columns_mod._worker_count(None, job) == 2


def test_no_process_pool_falls_back_to_serial(many_chunks, small_batches, monkeypatch) -> None:
    serial = _read(many_chunks["mcap_ros2"], workers=0)

    def unavailable(*_args, **_kwargs):
        raise OSError("no semaphores here")

    monkeypatch.setattr(columns_mod, "ProcessPoolExecutor", unavailable)
    _assert_identical(serial, _read(many_chunks["mcap_ros2"], workers=2))


def test_broken_pool_reads_on_serially(many_chunks, small_batches, monkeypatch) -> None:
    serial = _read(many_chunks["mcap_ros2"], workers=0)
    monkeypatch.setattr(columns_mod, "_work", _dying_work)
    _assert_identical(serial, _read(many_chunks["mcap_ros2"], workers=2))


def test_walked_chunks_are_read_serially(many_chunks, small_batches, monkeypatch) -> None:
    # without message indexes every chunk is walked (it may declare channels): the workers
    # hand the unit back and the rest is read in this process, in order
    serial = _read(many_chunks["mcap_ros2"], workers=0)
    original = columns_mod.Bag.read_chunk

    def no_index(self, file_no, chunk_no, topics=None):
        self._files[file_no].chunks[chunk_no].index.clear()
        return original(self, file_no, chunk_no, topics)

    monkeypatch.setattr(columns_mod.Bag, "read_chunk", no_index)
    _assert_identical(serial, _read(many_chunks["mcap_ros2"], workers=2))


@pytest.mark.parametrize("which", [1, 5])
def test_corrupt_chunk_same_error_serial_and_parallel(
    many_chunks, small_batches, tmp_path, which
) -> None:
    from tvsmc_ros.bag.reader import _McapFile

    src = many_chunks["mcap_ros2"]
    mf = _McapFile(src)
    ref = mf.chunks[which]
    mf.close()
    data = bytearray(src.read_bytes())
    data[ref.data_offset + ref.data_len // 2] ^= 0x10
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(data))
    messages = []
    for workers in (0, 2):
        with pytest.raises(BagError) as info:
            _read(bad, workers=workers)
        assert "\n" not in str(info.value)
        messages.append(str(info.value))
    assert messages[0] == messages[1]


def test_out_of_order_reference_windows_parallel_equals_serial(
    tmp_path, small_batches, slab_use, monkeypatch
) -> None:
    # windows whose header stamps go back in time (or repeat) across batches: the workers'
    # pre-trimmed batches cannot follow on, and the rest is read serially, in order
    import dataclasses

    from bag_factory import _header

    msgs = experiment_messages(make_experiment(steps=400), window=7)
    refs = [i for i, m in enumerate(msgs) if m[0] == "/reference"]
    for k, stamp_of in ((25, 5), (31, 30)):
        topic, typ, log, msg = msgs[refs[k]]
        earlier = msgs[refs[stamp_of]][3].header.stamp
        stamp_ns = earlier.sec * NS + earlier.nanosec
        msgs[refs[k]] = (topic, typ, log, dataclasses.replace(msg, header=_header(stamp_ns)))
    path = write_mcap_ros2_file(tmp_path / "ooo.mcap", msgs, chunk_size=4096)
    serial = _read(path, workers=0)
    refused = []
    original = columns_mod._TrajectorySink.can_take

    def spy(self, trimmed):
        ok = original(self, trimmed)
        refused.append(not ok)
        return ok

    monkeypatch.setattr(columns_mod._TrajectorySink, "can_take", spy)
    _assert_identical(serial, _read(path, workers=2))
    assert any(refused)


def test_prefetch_keeps_bag_order_and_surfaces_errors_in_place(monkeypatch) -> None:
    """The serial path's read-ahead thread: chunks come out in unit order, and an error while
    loading unit k is raised after the chunks of units < k have been handed out."""
    from tvsmc_ros.bag import columns

    def load(bag: object, unit: tuple[int, tuple[int, ...], int], wanted: list[str]):
        if unit[0] == 5:
            raise columns.BagError("unit 5 is corrupt")
        yield from (f"u{unit[0]}c{k}" for k in unit[1])

    monkeypatch.setattr(columns, "_load", load)
    units = [(i, (0, 1), 0) for i in range(8)]
    got: list[str] = []
    with pytest.raises(columns.BagError, match="unit 5"):
        for chunk in columns._prefetched(None, units, []):  # type: ignore[arg-type]
            got.append(chunk)  # type: ignore[arg-type]
    assert got == [f"u{i}c{k}" for i in range(5) for k in (0, 1)]
    ok = [(i, (0,), 0) for i in range(4) if i != 5]
    assert list(columns._prefetched(None, ok, [])) == [f"u{i}c0" for i in range(4)]  # type: ignore[arg-type]


def test_rows_are_preallocated_from_the_count_and_grow_past_it() -> None:
    rows = columns_mod._Rows(capacity=5000)
    rows.fortran.add("f")
    rows.add(c=np.ones((3000, 2)), f=np.ones((3000, 2)))
    assert rows.cols["c"].shape == (5000, 2) and rows.cols["f"].shape == (5000, 2)
    rows.add(c=np.zeros((3000, 2)), f=np.zeros((3000, 2)))  # past the count: doubled
    assert rows.cols["c"].shape == (10_000, 2)
    for key in ("c", "f"):
        got = rows.get(key, np.empty((0, 2)))
        assert got.shape == (6000, 2) and got[:3000].all() and not got[3000:].any()
        assert got.flags["F_CONTIGUOUS" if key == "f" else "C_CONTIGUOUS"]


def test_rows_start_small_where_the_reservation_is_refused(monkeypatch) -> None:
    real_empty = np.empty

    def refusing(shape, *args, **kwargs):
        if (shape[0] if isinstance(shape, tuple) else shape) > 100_000:
            raise MemoryError("no such reservation here")
        return real_empty(shape, *args, **kwargs)

    monkeypatch.setattr(columns_mod.np, "empty", refusing)
    rows = columns_mod._Rows(capacity=10**9)  # a count a corrupt summary may claim
    rows.add(x=np.arange(10.0))
    assert rows.cols["x"].shape == (1024,)
    rows.add(x=np.arange(2000.0))
    assert np.array_equal(rows.get("x", np.empty(0)), np.r_[np.arange(10.0), np.arange(2000.0)])


@pytest.mark.parametrize("order", ["C", "F"])
@pytest.mark.parametrize("refused", [False, True])
def test_large_columns_are_prefaulted_a_bounded_way_ahead(monkeypatch, order, refused) -> None:
    """Columns past the prefault threshold: values exact whether the kernel takes the advice
    or not, and the pages asked for never run more than the ahead window past the rows
    written, however large the (overstated) count."""
    asked: list[tuple[int, int]] = []
    real_later = columns_mod.prefault_later

    def later(owner, address, nbytes):
        asked.append((address, nbytes))
        real_later(owner, address, nbytes)

    if refused:
        monkeypatch.setattr(columns_mod, "prefault", lambda *_a: False)
    monkeypatch.setattr(columns_mod, "prefault_later", later)
    rows = columns_mod._Rows(capacity=20_000_000)  # 320 MB reserved for (N, 2) float64
    if order == "F":
        rows.fortran.add("x")
    rng = np.random.default_rng(7)
    blocks = [rng.standard_normal((int(m), 2)) for m in rng.integers(1, 40_000, 40)]
    for b in blocks:
        rows.add(x=b)
        col, size = rows.cols["x"], rows.size["x"]
        item = col.strides[0] if order == "C" else col.itemsize
        ahead = columns_mod._PREFAULT_AHEAD // item
        assert refused or rows.ready["x"] <= size + ahead  # (refused: never asked again)
        lanes = (
            [col.ctypes.data]
            if order == "C"
            else [col.ctypes.data + j * col.shape[0] * 8 for j in range(2)]
        )
        for address, nbytes in asked:
            lane = max(base for base in lanes if base <= address)
            assert (address + nbytes - lane) // item <= size + ahead
    got = rows.get("x", np.empty((0, 2)))
    assert np.array_equal(got, np.concatenate(blocks))
    assert got.flags["F_CONTIGUOUS" if order == "F" else "C_CONTIGUOUS"]
    assert bool(asked) != refused
