"""Session-wide test environment: DDS stays on localhost, each pytest session owns a domain id.

The domain id is claimed by :func:`tvsmc_ros.domain.claim_domain_id` (an id in 1..101 under an
exclusive ``flock``), so parallel test sessions and ``tvsmc run`` on one machine never cross-talk.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

from tvsmc_ros.domain import claim_domain_id


def _ament_prefix() -> str:
    prefixes = [p for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    if sys.prefix not in prefixes:
        prefixes.insert(0, sys.prefix)
    return os.pathsep.join(prefixes)


def pytest_configure(config: pytest.Config) -> None:
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    os.environ.pop("ROS_LOCALHOST_ONLY", None)
    os.environ.setdefault("ROS_DOMAIN_ID", str(claim_domain_id()))
    os.environ["AMENT_PREFIX_PATH"] = _ament_prefix()
    os.environ.setdefault("RCUTILS_LOGGING_BUFFERED_STREAM", "0")


@pytest.fixture(scope="session")
def ros_env() -> Iterator[dict[str, str]]:
    """Environment for child processes that join this session's DDS domain on localhost."""
    env = dict(os.environ)
    repo = str(Path(__file__).resolve().parents[1])
    env["PYTHONPATH"] = os.pathsep.join(p for p in (repo, env.get("PYTHONPATH", "")) if p)
    env["PYTHONUNBUFFERED"] = "1"
    yield env
