"""Running a sweep: the runs split into blocks, one batched simulation task per block and
controller, executed in-process or on a Dask cluster, then put back in run order.

A block is a contiguous range of run indices (:func:`split_blocks`); each task simulates its
block with :func:`~tvsmc_ros.core.batch.simulate_batch`. Runs are independent element-wise
computations, so the per-run results do not depend on the block split or on where a task runs
(``test_runner.py`` checks it bit for bit).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from tvsmc_ros.core.batch import BatchResult, BatchScenario, concat_results, simulate_batch
from tvsmc_ros.core.batch_laws import BATCH_MODES
from tvsmc_ros.core.config import ConfigError

#: Modes whose config has the prescribed time ``tf`` (set from the sweep's ``tf``).
TF_MODES = ("rtvsmc", "atvsmc")


def split_blocks(n_runs: int, n_blocks: int) -> list[slice]:
    """Contiguous slices covering 0..n_runs-1, sizes differing by at most one.

    ``n_blocks`` is capped at ``n_runs`` (no empty block).
    """
    if isinstance(n_blocks, bool) or not isinstance(n_blocks, int) or n_blocks < 1:
        raise ConfigError("blocks", n_blocks, "must be an integer >= 1")
    nb = min(n_blocks, n_runs)
    edges = [(n_runs * i) // nb for i in range(nb + 1)]
    return [slice(edges[i], edges[i + 1]) for i in range(nb)]


@dataclass(frozen=True)
class BlockTask:
    """One unit of work: controller ``mode`` on the runs ``start:stop`` of a sweep.

    Attributes
    ----------
    mode : str
        Controller mode.
    config : dict
        Controller options (mapping form).
    batch : BatchScenario
        The runs of this block only.
    start, stop : int
        Their indices in the whole sweep.
    tf, tol : float
        Evaluation horizon [s] and tolerance [rad].
    """

    mode: str
    config: dict[str, Any]
    batch: BatchScenario = field(repr=False)
    start: int
    stop: int
    tf: float
    tol: float


def run_block(task: BlockTask) -> BatchResult:
    """Simulate one block (what a Dask worker runs)."""
    return simulate_batch(task.batch, task.mode, task.config, tf=task.tf, tol=task.tol)


def controller_config(
    mode: str, tf: float, overrides: Mapping[str, Mapping[str, Any]] | None = None
) -> dict[str, Any]:
    """Options of ``mode`` for a sweep: the defaults, ``tf`` for the TVSMC laws, overrides."""
    if mode not in BATCH_MODES:
        raise ConfigError("controllers", mode, f"must be among {', '.join(BATCH_MODES)}")
    cfg: dict[str, Any] = {"tf": tf} if mode in TF_MODES else {}
    if overrides and mode in overrides:
        cfg.update(overrides[mode])
    return cfg


def make_tasks(
    batch: BatchScenario,
    controllers: Sequence[str],
    *,
    blocks: int,
    tf: float,
    tol: float,
    overrides: Mapping[str, Mapping[str, Any]] | None = None,
) -> list[BlockTask]:
    """One task per (controller, block), controllers in the given order."""
    if not controllers:
        raise ConfigError("controllers", list(controllers), "must name at least one controller")
    slices = split_blocks(batch.n_runs, blocks)
    return [
        BlockTask(
            mode=m,
            config=controller_config(m, tf, overrides),
            batch=batch.subset(sl),
            start=int(sl.start),
            stop=int(sl.stop),
            tf=tf,
            tol=tol,
        )
        for m in controllers
        for sl in slices
    ]


def run_tasks(tasks: Sequence[BlockTask], client: Any = None) -> dict[str, BatchResult]:
    """Run ``tasks`` in-process (``client`` None) or on a ``dask.distributed.Client``.

    Returns
    -------
    dict
        Mode -> the results of all its runs in run order.
    """
    if client is None:
        results = [run_block(t) for t in tasks]
    else:
        futures = [client.submit(run_block, t, pure=False) for t in tasks]
        results = client.gather(futures)
    by_mode: dict[str, list[tuple[int, BatchResult]]] = {}
    for t, r in zip(tasks, results, strict=True):
        by_mode.setdefault(t.mode, []).append((t.start, r))
    out: dict[str, BatchResult] = {}
    for mode, parts in by_mode.items():
        parts.sort(key=lambda p: p[0])
        out[mode] = concat_results([r for _, r in parts])
    return out


def run_sweep(
    batch: BatchScenario,
    controllers: Sequence[str],
    *,
    tf: float = 1.0,
    tol: float = 1e-2,
    blocks: int = 1,
    client: Any = None,
    overrides: Mapping[str, Mapping[str, Any]] | None = None,
) -> dict[str, BatchResult]:
    """Every controller on every run of ``batch``, split into ``blocks`` blocks per controller.

    Parameters
    ----------
    batch : BatchScenario
        The sampled runs (:func:`~tvsmc_ros.sweep.sampling.sample_runs`).
    controllers : sequence of str
        Modes, among :data:`~tvsmc_ros.core.batch_laws.BATCH_MODES`.
    tf : float
        Prescribed time of the TVSMC laws and evaluation horizon after t0 [s].
    tol : float
        Error tolerance [rad].
    blocks : int
        Blocks per controller (one task each).
    client : dask.distributed.Client, optional
        Run the tasks there; None runs them in this process.
    overrides : mapping, optional
        Mode -> extra controller options.

    Returns
    -------
    dict
        Mode -> :class:`BatchResult` of all runs, in run order.
    """
    tasks = make_tasks(batch, controllers, blocks=blocks, tf=tf, tol=tol, overrides=overrides)
    return run_tasks(tasks, client)
