"""Mutated bags through the reader: each reads or raises BagError, never else, never hangs."""

from __future__ import annotations

import signal
from pathlib import Path

import pytest
from bag_factory import (
    experiment_messages,
    make_experiment,
    write_mcap_ros2_file,
    write_rosbags_bag,
)
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from tvsmc_ros.bag.columns import JOINT_STATE, MULTI_ARRAY, TRAJECTORY, read_columns
from tvsmc_ros.bag.reader import BagError, open_bag

EXAMPLES = 1100
WANTED = {
    "/joint_states": JOINT_STATE,
    "/tvsmc/diagnostics": MULTI_ARRAY,
    "/effort_controller/commands": MULTI_ARRAY,
    "/reference": TRAJECTORY,
}
_seen = {"read": 0, "error": 0}


class _Originals(list):
    def __repr__(self) -> str:
        return f"<{len(self)} original bags>"


@pytest.fixture(scope="module")
def originals(tmp_path_factory) -> _Originals:
    root = tmp_path_factory.mktemp("fuzz")
    msgs = experiment_messages(make_experiment(steps=25), reference_every=5, window=4)
    m2 = write_mcap_ros2_file(root / "m2.mcap", msgs, chunk_size=2048)
    rb = write_rosbags_bag(root / "rb", msgs, compressed=False)
    rz = write_rosbags_bag(root / "rz", msgs, compressed=True)
    files = [m2, next(rb.glob("*.mcap")), next(rz.glob("*.mcap"))]
    return _Originals(f.read_bytes() for f in files)


mutation = st.one_of(
    st.tuples(st.just("flip"), st.floats(0, 1, exclude_max=True), st.integers(0, 7)),
    st.tuples(st.just("byte"), st.floats(0, 1, exclude_max=True), st.integers(0, 255)),
    st.tuples(st.just("cut"), st.floats(0, 1, exclude_max=True), st.just(0)),
    st.tuples(st.just("zero8"), st.floats(0, 1, exclude_max=True), st.just(0)),
)


def _mutate(data: bytes, ops) -> bytes:
    buf = bytearray(data)
    for op, where, arg in ops:
        if not buf:
            break
        i = int(where * len(buf))
        if op == "flip":
            buf[i] ^= 1 << arg
        elif op == "byte":
            buf[i] = arg
        elif op == "cut":
            del buf[i:]
        else:
            buf[i : i + 8] = bytes(min(8, len(buf) - i))
    return bytes(buf)


def _alarm(_signum, _frame):
    raise TimeoutError("reader hung on a mutated bag")


def _read_all(path: Path) -> None:
    with open_bag(path) as bag:
        bag.topics()
        for _ in bag.messages():
            pass
        read_columns(bag, {k: v for k, v in WANTED.items() if k in bag.topics()})


@settings(
    max_examples=EXAMPLES,
    deadline=None,
    database=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
@given(which=st.integers(0, 2), ops=st.lists(mutation, min_size=1, max_size=4))
def test_mutated_bag_reads_or_raises_bag_error(originals, tmp_path, which, ops) -> None:
    path = tmp_path / "m.mcap"
    path.write_bytes(_mutate(originals[which], ops))
    old = signal.signal(signal.SIGALRM, _alarm)
    signal.alarm(5)
    try:
        _read_all(path)
        _seen["read"] += 1
    except BagError as exc:
        assert "\n" not in str(exc)
        _seen["error"] += 1
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)


def test_fuzz_exercised_both_outcomes() -> None:
    # runs after the fuzz test in file order: the mutations must have hit both outcomes
    assert _seen["read"] + _seen["error"] >= EXAMPLES
    assert _seen["read"] > 0 and _seen["error"] > 0
