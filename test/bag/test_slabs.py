"""Shared slabs carrying a worker's arrays to the parent (tvsmc_ros.bag.slabs)."""

from __future__ import annotations

import multiprocessing

import numpy as np
import pytest

from tvsmc_ros.bag import slabs
from tvsmc_ros.bag.slabs import SlabRef, Slabs


def _result(rng: np.random.Generator) -> object:
    """A worker result's shape: lists of (topic, kind, payload) with tuples and dicts."""
    block = rng.standard_normal((300, 3))
    return [
        [
            ("/a", "items", [(("j1", "j2"), None, {"position": np.asfortranarray(block)})]),
            ("/b", "items", [(("x",), (2,), 5, rng.integers(0, 9, 400), block[::2, 1])]),
            ("/c", "trimmed", (("n",), np.arange(3), (np.ones((1, 2)), np.empty((0, 2))))),
        ]
    ]


def _equal(a: object, b: object) -> bool:
    if isinstance(a, np.ndarray):
        assert isinstance(b, np.ndarray)
        return a.dtype == b.dtype and a.shape == b.shape and np.array_equal(a, b)
    if isinstance(a, list | tuple):
        return type(a) is type(b) and len(a) == len(b) and all(map(_equal, a, b))  # type: ignore[arg-type]
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(_equal(a[k], b[k]) for k in a)  # type: ignore[attr-defined]
    return a == b


def _refs(obj: object) -> list[SlabRef]:
    found: list[SlabRef] = []
    slabs._walk(obj, lambda x: found.append(x) if isinstance(x, SlabRef) else x)
    return found


def test_round_trip_keeps_values_types_and_memory_order() -> None:
    original = _result(np.random.default_rng(1))
    s = Slabs(2, 1 << 20)
    packed = s.pack(1, original)
    refs = _refs(packed)
    assert len(refs) == 3  # the three arrays of at least MIN_BYTES; the small ones stay
    assert any(r.fortran for r in refs)
    for copy in (False, True):
        back = s.unpack(1, packed, copy=copy)
        assert _equal(back, original)
        position = back[0][0][2][0][2]["position"]  # type: ignore[index]
        assert position.flags.f_contiguous  # as pickle would return it
        strided = back[0][1][2][0][4]  # type: ignore[index]
        assert strided.flags.c_contiguous  # a non-contiguous array comes back contiguous


def test_views_see_the_next_pack_and_copies_do_not() -> None:
    s = Slabs(1, 1 << 16)
    first = np.arange(1000, dtype=np.float64)
    packed = s.pack(0, [first])
    view = s.unpack(0, packed, copy=False)[0]  # type: ignore[index]
    kept = s.unpack(0, packed, copy=True)[0]  # type: ignore[index]
    s.pack(0, [np.zeros(1000)])  # the slot reused for the next batch
    assert not np.any(view)  # a view is only valid until then
    assert np.array_equal(kept, first)


def test_what_does_not_fit_stays_in_the_result() -> None:
    s = Slabs(1, 10_000)
    a, b, c = np.ones(1000), np.ones(1000), np.ones(200)  # 8000, 8000, 1600 bytes
    objects = np.array([object()] * 100)
    packed = s.pack(0, (a, b, c, objects))
    assert isinstance(packed, tuple)
    assert isinstance(packed[0], SlabRef)
    assert packed[1] is b  # no room left after a
    assert isinstance(packed[2], SlabRef)  # but room for c
    assert packed[3] is objects  # Python objects are never copied as bytes
    assert _equal(s.unpack(0, packed, copy=False), (a, b, c, objects))


def _child_packs(s: Slabs, conn) -> None:  # type: ignore[no-untyped-def]
    conn.send(s.pack(0, [np.arange(5000, dtype=np.int64) * 3]))
    conn.close()


def test_a_forked_worker_packs_and_the_parent_reads_the_same_memory() -> None:
    s = Slabs(1, 1 << 16)
    ctx = multiprocessing.get_context("fork")
    parent, child = ctx.Pipe()
    proc = ctx.Process(target=_child_packs, args=(s, child))
    proc.start()
    packed = parent.recv()
    proc.join(10)
    assert proc.exitcode == 0
    (ref,) = _refs(packed)
    assert ref.shape == (5000,)
    assert np.array_equal(s.unpack(0, packed, copy=True)[0], np.arange(5000) * 3)  # type: ignore[index]


@pytest.mark.parametrize(("count", "size"), [(0, 10), (2, 0)])
def test_slab_counts_and_sizes_must_be_positive(count: int, size: int) -> None:
    with pytest.raises(ValueError, match="must be positive"):
        Slabs(count, size)
