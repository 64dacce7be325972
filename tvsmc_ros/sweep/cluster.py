"""Where sweep tasks run: a Dask client on a local cluster or on an existing scheduler.

The local cluster is processes on this machine bound to 127.0.0.1 only (scheduler, nannies and
workers, and the scheduler's and workers' small HTTP health servers, on free ports), with the
scheduler and worker dashboards disabled, one thread per worker (each task is
a single-threaded batched simulation). ``scheduler="tcp://host:port"`` connects to a running
scheduler instead (its workers must be able to import ``tvsmc_ros``). Dask is imported only
here and only when a client is requested, so in-process sweeps do not need it.
"""

from __future__ import annotations

import logging
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

from tvsmc_ros.core.config import ConfigError

#: Interface every local-cluster socket binds to.
LOCAL_HOST = "127.0.0.1"


@contextmanager
def dask_client(
    scheduler: str | None = None, workers: int = 2, *, timeout: float = 60.0
) -> Iterator[Any]:
    """A ``dask.distributed.Client``, closed (with its local cluster) on exit.

    Parameters
    ----------
    scheduler : str, optional
        Address ``tcp://host:port`` of an existing scheduler; None starts a local cluster.
    workers : int
        Worker processes of the local cluster (>= 1; ignored with ``scheduler``).
    timeout : float
        Seconds to wait for the connection [s].

    Raises
    ------
    ConfigError
        On a bad address or worker count.
    """
    from dask.distributed import Client, LocalCluster

    if scheduler is not None:
        if not isinstance(scheduler, str) or "://" not in scheduler:
            raise ConfigError("scheduler", scheduler, "must be an address tcp://host:port")
        client = Client(scheduler, timeout=timeout)
        try:
            yield client
        finally:
            client.close()
        return
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ConfigError("workers", workers, "must be an integer >= 1")
    cluster = LocalCluster(
        n_workers=workers,
        threads_per_worker=1,
        processes=True,
        host=LOCAL_HOST,
        protocol="tcp://",
        dashboard_address=None,
        worker_dashboard_address=None,
        silence_logs=logging.ERROR,
        # dashboard off (dashboard_address=None); the scheduler's remaining HTTP routes
        # (health) then default to port 8787: bind them to a free port on 127.0.0.1 instead
        scheduler_kwargs={"dashboard_address": f"{LOCAL_HOST}:0"},
    )
    try:
        client = Client(cluster, timeout=timeout)
        try:
            yield client
        finally:
            client.close()
    finally:
        cluster.close()
