"""Session-wide test environment: DDS stays on localhost, each pytest session owns a domain id.

The domain id is claimed by :func:`tvsmc_ros.domain.claim_domain_id` (an id in 1..101 under an
exclusive ``flock``), so parallel test sessions and ``tvsmc run`` on one machine never cross-talk.
"""

from __future__ import annotations

import contextlib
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


@pytest.fixture(scope="module", autouse=True)
def _module_domain() -> Iterator[None]:
    """Each test module gets a DDS domain of its own (held to the end of the session, never
    reused), so a process an earlier module left behind can never talk to a later module."""
    old = os.environ.get("ROS_DOMAIN_ID")
    # every id taken by other sessions: share the session's id
    with contextlib.suppress(RuntimeError):
        os.environ["ROS_DOMAIN_ID"] = str(claim_domain_id())
    yield
    if old is not None:
        os.environ["ROS_DOMAIN_ID"] = old


@pytest.fixture(scope="module")
def ros_env(_module_domain: None) -> Iterator[dict[str, str]]:
    """Environment for child processes that join this module's DDS domain on localhost."""
    env = dict(os.environ)
    repo = str(Path(__file__).resolve().parents[1])
    env["PYTHONPATH"] = os.pathsep.join(p for p in (repo, env.get("PYTHONPATH", "")) if p)
    env["PYTHONUNBUFFERED"] = "1"
    yield env
