"""Robustness-sweep throughput: R runs batched (in-process and on Dask) vs one at a time.

Workload: R sampled runs (SweepSpec defaults: ±20 % m, J; eq 77 × [0, 2]; q(0), q̇(0) ± 0.1)
of ``--duration`` s at 1 kHz control with RK4 at 1e-4 s, controller ``--controller``.
Baseline, measured in the same run: ``simulate()`` one run at a time (its compiled fast path for
RTVSMC/ATVSMC, the generic loop for the others) on the first ``--subset`` runs; the time for all
R runs is EXTRAPOLATED from that subset (printed as such). Then the same R runs batched:
``simulate_batch`` in this process (one block), and ``run_sweep`` on a local Dask cluster
(127.0.0.1, ``--workers`` processes, ``--blocks`` blocks), timed with and without the cluster
start. The subset's final errors are compared with the batch (same loop: max difference printed).

Usage: python bench/bench_sweep.py [--runs 1000] [--duration 10] [--subset 8] [--workers 2]
       [--blocks 4] [--controller rtvsmc] [--skip-dask]
Target: 1,000 runs of 10 s in < 60 s on a 2-core machine.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from dataclasses import replace
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
os.environ["PYTHONPATH"] = os.pathsep.join(
    p for p in (str(REPO), os.environ.get("PYTHONPATH", "")) if p
)
sys.path.insert(0, str(REPO))

import numpy as np  # noqa: E402

from tvsmc_ros.core.batch import simulate_batch  # noqa: E402
from tvsmc_ros.core.controllers import build_controller  # noqa: E402
from tvsmc_ros.core.jit import JIT_ENABLED  # noqa: E402
from tvsmc_ros.core.simulation import simulate  # noqa: E402
from tvsmc_ros.sweep.runner import controller_config, run_sweep  # noqa: E402
from tvsmc_ros.sweep.sampling import SweepSpec, sample_runs  # noqa: E402


def main() -> int:
    """Run the benchmark and print figures and ratios."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=1000)
    ap.add_argument("--duration", type=float, default=10.0)
    ap.add_argument("--subset", type=int, default=8)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--blocks", type=int, default=4)
    ap.add_argument("--controller", default="rtvsmc")
    ap.add_argument("--skip-dask", action="store_true")
    a = ap.parse_args()
    mode = a.controller
    cfg = controller_config(mode, 1.0)
    spec = SweepSpec(n_runs=a.runs, duration=a.duration, seed=0)
    batch = sample_runs(spec)
    print(
        f"{a.runs} runs x {a.duration:g} s, 1 kHz control, RK4 1e-4 s, {mode}; "
        f"numba {'on' if JIT_ENABLED else 'off'}; {os.cpu_count()} CPUs, load "
        f"{os.getloadavg()[0]:.1f}"
    )

    # warm-up: compile (or load the cache of) every kernel outside the timings
    simulate_batch(replace(batch.subset(slice(0, 2)), duration=0.01), mode, cfg)
    sc0 = batch.run_scenario(0)
    simulate(sc0.with_options(duration=0.01), build_controller(mode, sc0.nominal_model(), cfg))

    # baseline: one run at a time with simulate(), subset, extrapolated
    n_sub = min(a.subset, a.runs)
    finals = []
    t0 = time.perf_counter()
    for r in range(n_sub):
        sc = batch.run_scenario(r)
        res = simulate(sc, build_controller(mode, sc.nominal_model(), cfg))
        finals.append(res.e1[-1])
    t_one = (time.perf_counter() - t0) / n_sub
    t_serial = t_one * a.runs
    print(
        f"one at a time (simulate): {t_one * 1e3:.1f} ms per run measured on {n_sub} runs "
        f"-> {t_serial:.1f} s for {a.runs} runs (EXTRAPOLATED)"
    )

    # batched, in-process, one block
    t0 = time.perf_counter()
    br = simulate_batch(batch, mode, cfg)
    t_batch = time.perf_counter() - t0
    diff = float(np.abs(br.e1_final[:n_sub] - np.array(finals)).max())
    print(
        f"batched in-process (1 block): {t_batch:.1f} s   speed-up x{t_serial / t_batch:.1f} "
        f"vs one at a time; |Δ e1(t_end)| on the subset {diff:.1e} rad; "
        f"met tf {100 * br.met_tf.mean():.1f} %"
    )

    if not a.skip_dask:
        from tvsmc_ros.sweep.cluster import dask_client

        t0 = time.perf_counter()
        with dask_client(None, a.workers) as client:
            warm = replace(batch.subset(slice(0, 2)), duration=0.01)
            client.run(simulate_batch, warm, mode, cfg)  # load the numba cache per worker
            t_up = time.perf_counter() - t0
            t1 = time.perf_counter()
            dr = run_sweep(batch, [mode], tf=1.0, blocks=a.blocks, client=client)[mode]
            t_run = time.perf_counter() - t1
        t_total = time.perf_counter() - t0
        same = all(
            np.array_equal(getattr(dr, n), getattr(br, n), equal_nan=True) for n in br.ARRAYS
        )
        print(
            f"Dask local cluster ({a.workers} workers, {a.blocks} blocks): {t_run:.1f} s "
            f"compute + {t_up:.1f} s cluster start and warm-up = {t_total:.1f} s   speed-up "
            f"x{t_serial / t_total:.1f} vs one at a time, x{t_batch / t_total:.2f} vs "
            f"in-process batch; identical to the in-process batch: {same}"
        )
        best = min(t_batch, t_total)
    else:
        best = t_batch
    verdict = "meets" if best < 60.0 else "MISSES"
    print(f"best wall time {best:.1f} s for {a.runs} runs: {verdict} the < 60 s target")
    return 0


if __name__ == "__main__":
    sys.exit(main())
