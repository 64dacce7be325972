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


def test_trajectory_without_points_keeps_nothing() -> None:
    blobs = [bytes(TS.serialize_cdr(trajectory(k * 1000, ["a"], []), JT)) for k in range(3)]
    buf, spans = _chunk(blobs, [0, 1, 2])
    sink = _TrajectorySink("/reference")
    decode_spans(TRAJECTORY, buf, spans, "test", sink)
    cols = sink.finish()
    assert cols.stamp_ns.size == 0 and cols.window_stamp_ns.tolist() == [0, 1000, 2000]
