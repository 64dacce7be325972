"""numpy's huge-page advice switched off around the reader (tvsmc_ros.bag.memory)."""

from __future__ import annotations

import mmap

import numpy as np
import pytest

from tvsmc_ros.bag import columns, memory
from tvsmc_ros.bag.memory import ENV, no_hugepage_advice


@pytest.fixture
def switch():
    """numpy's setter, with the advice on before each test and numpy's state restored after."""
    setter = memory._switch()
    assert setter is not None, "numpy >= 1.24 (setup.py) has _set_madvise_hugepage"
    before = setter(True)
    yield setter
    setter(before)


def test_the_advice_is_off_inside_the_block_and_restored_after(monkeypatch, switch) -> None:
    monkeypatch.delenv(ENV, raising=False)
    with no_hugepage_advice() as changed:
        assert changed
        assert switch(False) is False  # the state inside the block was off
    assert switch(True) is True  # and on again after it


def test_the_advice_is_restored_when_the_block_raises(monkeypatch, switch) -> None:
    monkeypatch.delenv(ENV, raising=False)
    with pytest.raises(RuntimeError), no_hugepage_advice():
        raise RuntimeError("boom")
    assert switch(True) is True


def test_nested_blocks_restore_the_outer_state(monkeypatch, switch) -> None:
    monkeypatch.delenv(ENV, raising=False)
    with no_hugepage_advice():
        with no_hugepage_advice():
            pass
        assert switch(False) is False  # still off: the inner block restored "off"
    assert switch(True) is True


@pytest.mark.parametrize("value", ["0", "1"])
def test_the_users_environment_variable_wins(monkeypatch, switch, value) -> None:
    monkeypatch.setenv(ENV, value)
    with no_hugepage_advice() as changed:
        assert not changed
        assert switch(True) is True  # untouched: still what it was before the block


def test_read_columns_reads_without_the_advice(monkeypatch, switch) -> None:
    monkeypatch.delenv(ENV, raising=False)
    seen: list[bool] = []

    def probe(*_args: object) -> dict[str, object]:
        previous = switch(False)
        switch(previous)
        seen.append(previous)
        return {}

    monkeypatch.setattr(columns, "_read_columns", probe)
    assert columns.read_columns(None, {}) == {}  # type: ignore[arg-type]
    assert seen == [False]
    assert switch(True) is True


def test_blocks_overlapping_in_two_threads_restore_the_advice_once_both_left(
    monkeypatch, switch
) -> None:
    import threading

    monkeypatch.delenv(ENV, raising=False)
    a_in, a_out, b_in = threading.Event(), threading.Event(), threading.Event()
    seen: dict[str, bool] = {}

    def a() -> None:
        with no_hugepage_advice():
            a_in.set()
            b_in.wait(5)
        a_out.set()

    def b() -> None:
        a_in.wait(5)
        with no_hugepage_advice():
            b_in.set()
            a_out.wait(5)  # a has left its block; b is still inside its own
            previous = switch(False)
            switch(previous)
            seen["b after a left"] = previous

    threads = [threading.Thread(target=f) for f in (a, b)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(10)
    assert seen == {"b after a left": False}  # still off: b's block had not ended
    assert switch(True) is True  # and on again once both had


# --- prefaulting ------------------------------------------------------------------------------


def _resident_pages(a: np.ndarray) -> int:
    """Pages of ``a``'s buffer in memory (mincore), the first partial page excluded."""
    import ctypes

    libc = ctypes.CDLL(None, use_errno=True)
    page = mmap.PAGESIZE
    start = -(-a.ctypes.data // page) * page
    n = (a.ctypes.data + a.nbytes - start) // page
    vec = (ctypes.c_ubyte * n)()
    libc.mincore.argtypes = [ctypes.c_void_p, ctypes.c_size_t, ctypes.c_void_p]
    assert libc.mincore(ctypes.c_void_p(start), n * page, vec) == 0, ctypes.get_errno()
    return sum(v & 1 for v in vec)


def _fresh(nbytes: int) -> np.ndarray:
    return np.frombuffer(mmap.mmap(-1, nbytes), dtype=np.uint8)  # untouched anonymous pages


def test_prefault_makes_pages_resident_and_changes_no_byte() -> None:
    a = _fresh(64 << 20)
    a[: 1 << 20] = np.arange(1 << 20) % 251  # some pages written before
    before = a[: 1 << 20].copy()
    assert _resident_pages(a) < (4 << 20) // mmap.PAGESIZE
    assert memory.prefault(a.ctypes.data + 12345, a.nbytes - 12345)  # unaligned start
    assert _resident_pages(a) >= a.nbytes // mmap.PAGESIZE - 1
    assert np.array_equal(a[: 1 << 20], before) and not a[1 << 20 :].any()


def test_prefault_later_runs_on_its_thread_and_in_a_forked_child() -> None:
    import os
    import time

    def populated_soon(a: np.ndarray) -> bool:
        memory.prefault_later(a, a.ctypes.data, a.nbytes)
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline:
            if _resident_pages(a) >= a.nbytes // mmap.PAGESIZE - 1:
                return True
            time.sleep(0.01)
        return False

    assert populated_soon(_fresh(16 << 20))
    pid = os.fork()
    if pid == 0:  # the child has no copy of the parent's thread: it must start its own
        os._exit(0 if populated_soon(_fresh(16 << 20)) else 1)
    _, status = os.waitpid(pid, 0)
    assert os.waitstatus_to_exitcode(status) == 0


def test_a_refused_prefault_is_not_asked_again(monkeypatch) -> None:
    calls: list[int] = []

    def refusing(*args: object) -> int:
        calls.append(1)
        return -1

    monkeypatch.setattr(memory, "_usable", True)
    monkeypatch.setattr(memory, "_madvise", refusing)
    a = _fresh(1 << 20)
    assert not memory.prefault(a.ctypes.data, a.nbytes)
    assert not memory.prefault(a.ctypes.data, a.nbytes)
    assert calls == [1]
