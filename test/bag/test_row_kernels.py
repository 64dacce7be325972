"""The row kernels equal the numpy gathers they replace, refuse reads outside the buffer, and
the column reader gives bit-identical columns with and without them.

With numba missing (or ``TVSMC_JIT=0``) the kernels run as plain Python: every test here still
compares two different code paths."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from bag_factory import experiment_messages, make_experiment, write_mcap_ros2_file

import tvsmc_ros.bag.columns as columns_mod
from tvsmc_ros.bag import row_kernels
from tvsmc_ros.bag.columns import CLOCK, JOINT_STATE, MULTI_ARRAY, TRAJECTORY, read_columns
from tvsmc_ros.bag.reader import BagError, open_bag

RNG = np.random.default_rng(7)


def _buffer_and_starts(n: int, length: int) -> tuple[np.ndarray, np.ndarray]:
    """Random bytes; ``n`` message starts, unevenly spaced and at every alignment."""
    gaps = RNG.integers(0, 13, size=n)
    starts = np.cumsum(length + gaps) - length - gaps[0] + 3
    buf = RNG.integers(0, 256, size=int(starts[-1]) + length + 5, dtype=np.uint8)
    return buf, starts.astype(np.int64)


def _rows(buf: np.ndarray, starts: np.ndarray, length: int) -> np.ndarray:
    return np.stack([buf[s : s + length] for s in starts.tolist()])


def test_gathers_equal_numpy_views() -> None:
    length = 61
    buf, starts = _buffer_and_starts(300, length)
    rows = _rows(buf, starts, length)
    offs = np.array([0, 5, 13, 53], dtype=np.int64)
    f8 = row_kernels.gather_f8(buf, starts, length, offs).view("<f8")
    want = np.stack([np.ascontiguousarray(rows[:, o : o + 8]).view("<f8")[:, 0] for o in offs], 1)
    assert f8.tobytes() == want.tobytes()  # bit for bit, NaN patterns included
    for signed, code in ((True, "<i4"), (False, "<u4")):
        got = row_kernels.gather_int32(buf, starts, length, offs, signed)
        exp = np.stack(
            [np.ascontiguousarray(rows[:, o : o + 4]).view(code)[:, 0] for o in offs], 1
        ).astype(np.int64)
        assert got.dtype == np.int64 and np.array_equal(got, exp)
    assert (row_kernels.gather_int32(buf, starts, length, offs, True) < 0).any()


def test_digits_and_structure_match() -> None:
    length = 40
    buf, starts = _buffer_and_starts(50, length)
    ref = buf[starts[0] : starts[0] + length].copy()
    ref[10:19] = np.frombuffer(b"123456789", np.uint8)
    for s in starts.tolist():
        buf[s : s + length] = ref
        buf[s + 10 : s + 19] = np.frombuffer(str(RNG.integers(10**8, 10**9)).encode(), np.uint8)
    bad_struct, bad_digit = 7, 11
    buf[starts[bad_struct] + 30] ^= 0x40
    buf[starts[bad_digit] + 12] = ord("x")
    word_offs = np.array([0, 8, 24, 32], dtype=np.int64)  # covers bytes 0-15, 24-39
    mask_bytes = np.full(length, 0xFF, np.uint8)
    mask_bytes[10:19] = 0  # the digits are values, not structure
    cols = (word_offs[:, None] + np.arange(8)).ravel()
    word_mask = mask_bytes[cols].view("<u8")
    word_ref = (ref[cols] & mask_bytes[cols]).view("<u8")
    digits = np.arange(10, 19, dtype=np.int64)
    ok = row_kernels.rows_match(buf, starts, length, word_offs, word_mask, word_ref, digits)
    assert np.flatnonzero(~ok).tolist() == [bad_struct, bad_digit]
    good = starts[ok]
    values = row_kernels.digits_value(buf, good, length, 10, 9)
    assert values.tolist() == [int(bytes(buf[s + 10 : s + 19])) for s in good.tolist()]


@pytest.mark.parametrize(
    "call",
    [
        lambda b, s: row_kernels.gather_f8(b, s + 10_000, 16, np.array([0], np.int64)),
        lambda b, s: row_kernels.gather_f8(b, s, 16, np.array([9], np.int64)),
        lambda b, s: row_kernels.gather_f8(b, s - 10**6, 16, np.array([0], np.int64)),
        lambda b, s: row_kernels.gather_int32(b, s, 16, np.array([13], np.int64), True),
        lambda b, s: row_kernels.digits_value(b, s, 16, 10, 7),
        lambda b, s: row_kernels.rows_match(
            b, s, 16, np.array([12], np.int64), np.zeros(1, np.uint64), np.zeros(1, np.uint64),
            np.zeros(0, np.int64),
        ),
    ],
    ids=["past_the_end", "offset_past_row", "negative_start", "int_past_row", "digits_past_row",
         "word_past_row"],
)
def test_reads_outside_refused(call) -> None:
    buf, starts = _buffer_and_starts(20, 16)
    with pytest.raises(IndexError):
        call(buf, starts)


def test_a_kernel_refusal_is_a_bag_error() -> None:
    buf, starts = _buffer_and_starts(5, 16)
    rows = columns_mod._Rows2D(buf, 0, 0, 5, 16, starts + buf.size)
    with pytest.raises(BagError, match="corrupt message layout"):
        rows.at("<f8", np.array([0], np.int64))


WANTED = {
    "/joint_states": JOINT_STATE,
    "/tvsmc/diagnostics": MULTI_ARRAY,
    "/effort_controller/commands": MULTI_ARRAY,
    "/reference": TRAJECTORY,
    "/clock": CLOCK,
}


def _read(path: Path) -> dict:
    with open_bag(path) as bag:
        return read_columns(bag, WANTED, workers=0)


def test_columns_identical_with_and_without_kernels(tmp_path: Path, monkeypatch) -> None:
    msgs = experiment_messages(make_experiment(steps=300), with_clock=True, window=7)
    path = write_mcap_ros2_file(tmp_path / "k.mcap", msgs, chunk_size=4096)
    monkeypatch.setattr(row_kernels, "ENABLED", True)
    with_kernels = _read(path)
    monkeypatch.setattr(row_kernels, "ENABLED", False)
    numpy_only = _read(path)
    assert with_kernels.keys() == numpy_only.keys() == WANTED.keys()
    for topic, cols in with_kernels.items():
        for name, x in vars(cols).items():
            y = vars(numpy_only[topic])[name]
            if isinstance(x, np.ndarray):
                assert x.dtype == y.dtype and x.shape == y.shape, (topic, name)
                assert x.tobytes() == y.tobytes(), (topic, name)
            else:
                assert x == y, (topic, name)
    assert with_kernels["/joint_states"].stamp_ns.size == 300
