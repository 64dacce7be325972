"""Monte Carlo robustness sweep of the controllers on the offline simulator (docs/SWEEP.md).

- :mod:`~tvsmc_ros.sweep.sampling`: what is drawn (plant parameters, disturbance scale,
  initial state) and how (:class:`SweepSpec`, :func:`sample_runs`);
- :mod:`~tvsmc_ros.sweep.runner`: blocks of runs as batched simulation tasks, in-process or on
  a Dask client (:func:`run_sweep`);
- :mod:`~tvsmc_ros.sweep.cluster`: the Dask client (local cluster on 127.0.0.1 or a scheduler);
- :mod:`~tvsmc_ros.sweep.summary`: per-controller fractions and distributions as JSON;
- :mod:`~tvsmc_ros.sweep.plots`: ECDF and histogram figures.

Dask and matplotlib are imported only by the modules that need them.
"""

from __future__ import annotations

from tvsmc_ros.sweep.runner import run_sweep
from tvsmc_ros.sweep.sampling import SweepSpec, sample_runs

__all__ = ["SweepSpec", "run_sweep", "sample_runs"]
