"""Sweep runner: blocks cover the runs, results come back in run order and do not depend on
the block split, in-process or on a local Dask cluster."""

from __future__ import annotations

import numpy as np
import pytest

from tvsmc_ros.core.batch import BatchResult, simulate_batch
from tvsmc_ros.core.batch_laws import BATCH_MODES
from tvsmc_ros.core.config import ConfigError
from tvsmc_ros.sweep.cluster import dask_client
from tvsmc_ros.sweep.runner import controller_config, make_tasks, run_sweep, split_blocks
from tvsmc_ros.sweep.sampling import SweepSpec, sample_runs


def _same(a: BatchResult, b: BatchResult) -> None:
    assert (a.mode, a.tf, a.tol) == (b.mode, b.tf, b.tol)
    for name in a.ARRAYS:
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)


@pytest.mark.parametrize(("n", "k"), [(10, 3), (7, 7), (5, 9), (1, 1), (100, 8)])
def test_blocks_are_contiguous_balanced_and_cover_everything(n: int, k: int) -> None:
    sl = split_blocks(n, k)
    assert len(sl) == min(n, k)
    assert sl[0].start == 0 and sl[-1].stop == n
    assert all(a.stop == b.start for a, b in zip(sl, sl[1:], strict=False))
    sizes = [s.stop - s.start for s in sl]
    assert min(sizes) >= 1 and max(sizes) - min(sizes) <= 1


def test_bad_block_counts_and_modes_are_refused() -> None:
    with pytest.raises(ConfigError, match="blocks"):
        split_blocks(3, 0)
    with pytest.raises(ConfigError, match="controllers"):
        controller_config("lqr", 1.0)
    with pytest.raises(ConfigError, match="controllers"):
        make_tasks(sample_runs(SweepSpec(n_runs=2)), [], blocks=1, tf=1.0, tol=1e-2)


def test_tf_goes_to_the_tvsmc_laws_only() -> None:
    assert controller_config("atvsmc", 0.7) == {"tf": 0.7}
    assert controller_config("ctpd", 0.7) == {}
    assert controller_config("rtvsmc", 0.7, {"rtvsmc": {"K": [90.0]}}) == {"tf": 0.7, "K": [90.0]}


def test_results_do_not_depend_on_the_block_split_in_process() -> None:
    batch = sample_runs(SweepSpec(n_runs=7, duration=0.3, seed=2))
    one = run_sweep(batch, ["rtvsmc", "ctpd"], tf=0.2, blocks=1)
    many = run_sweep(batch, ["rtvsmc", "ctpd"], tf=0.2, blocks=3)
    assert list(one) == ["rtvsmc", "ctpd"]
    for mode in one:
        _same(one[mode], many[mode])
    # and equal to one direct batched simulation of all runs
    _same(one["rtvsmc"], simulate_batch(batch, "rtvsmc", {"tf": 0.2}, tf=0.2))


@pytest.mark.parametrize("blocks", [4, 13])
def test_every_mode_is_bit_identical_across_splits_down_to_single_runs(blocks: int) -> None:
    # single-run blocks make every array length 1: no SIMD-vs-tail rounding differences
    batch = sample_runs(SweepSpec(n_runs=13, duration=0.15, seed=9))
    modes = list(BATCH_MODES)
    one = run_sweep(batch, modes, tf=0.1, blocks=1)
    split = run_sweep(batch, modes, tf=0.1, blocks=blocks)
    for mode in modes:
        _same(one[mode], split[mode])


def test_local_dask_cluster_gives_the_same_results() -> None:
    batch = sample_runs(SweepSpec(n_runs=6, duration=0.2, seed=4))
    local = run_sweep(batch, ["atvsmc", "anftsmc"], tf=0.1, blocks=1)
    with dask_client(None, workers=1) as client:
        remote = run_sweep(batch, ["atvsmc", "anftsmc"], tf=0.1, blocks=4, client=client)
    for mode in local:
        _same(local[mode], remote[mode])
