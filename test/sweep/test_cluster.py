"""Dask client: the local cluster lives on 127.0.0.1 only, with no dashboard; bad addresses and
an unreachable scheduler fail cleanly."""

from __future__ import annotations

import time
import urllib.error
import urllib.request

import pytest

from tvsmc_ros.core.config import ConfigError
from tvsmc_ros.sweep.cluster import LOCAL_HOST, dask_client


def test_local_cluster_binds_to_localhost_without_dashboard() -> None:
    with dask_client(None, workers=1) as client:
        info = client.scheduler_info()
        assert client.scheduler.address.startswith(f"tcp://{LOCAL_HOST}:")
        assert info["workers"]
        for addr, w in info["workers"].items():
            assert addr.startswith(f"tcp://{LOCAL_HOST}:")
            assert w["host"] == LOCAL_HOST
            assert w["nanny"].startswith(f"tcp://{LOCAL_HOST}:")
        assert client.dashboard_link is None or "8787" not in str(client.dashboard_link)
        # the scheduler's HTTP server keeps its health route but serves no dashboard page
        port = info["services"]["dashboard"]
        with urllib.request.urlopen(f"http://{LOCAL_HOST}:{port}/health", timeout=10) as r:
            assert r.status == 200
        with pytest.raises(urllib.error.HTTPError) as exc:
            urllib.request.urlopen(f"http://{LOCAL_HOST}:{port}/status", timeout=10)
        assert exc.value.code == 404
        # the scheduler's remaining HTTP server is on 127.0.0.1 too
        http = client.run_on_scheduler(
            lambda dask_scheduler: [
                s.getsockname()[0]
                for srv in [dask_scheduler.http_server]
                if srv is not None
                for s in srv._sockets.values()
            ]
        )
        assert http and all(h == LOCAL_HOST for h in http)
        assert client.submit(lambda x: x + 1, 41).result() == 42


def test_bad_cluster_arguments_are_refused() -> None:
    with pytest.raises(ConfigError, match="workers"), dask_client(None, workers=0):
        pass
    with pytest.raises(ConfigError, match="scheduler"), dask_client("localhost:8786"):
        pass


def test_unreachable_scheduler_raises_oserror_after_the_timeout() -> None:
    t0 = time.monotonic()
    with pytest.raises(OSError), dask_client("tcp://127.0.0.1:9", timeout=1.5):
        pass
    assert time.monotonic() - t0 < 30.0
