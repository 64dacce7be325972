"""Session-wide test environment: DDS stays on localhost, each pytest session owns a domain id.

The domain id is taken from 1..101 (the ids whose ports never collide with Linux ephemeral
ports) under an exclusive ``flock``, so parallel test sessions on one machine never cross-talk.
"""

from __future__ import annotations

import fcntl
import os
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

_LOCK_DIR = Path(os.environ.get("TMPDIR", "/tmp")) / "tvsmc_ros_domain_locks"
_held: list[object] = []


def _claim_domain_id() -> int:
    _LOCK_DIR.mkdir(parents=True, exist_ok=True)
    start = os.getpid() % 101
    for i in range(101):
        domain = 1 + (start + i) % 101
        fh = open(_LOCK_DIR / f"{domain}.lock", "w")  # noqa: SIM115 - held for the session
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            fh.close()
            continue
        _held.append(fh)
        return domain
    raise RuntimeError("no free ROS_DOMAIN_ID in 1..101 on this machine")


def _ament_prefix() -> str:
    prefixes = [p for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    if sys.prefix not in prefixes:
        prefixes.insert(0, sys.prefix)
    return os.pathsep.join(prefixes)


def pytest_configure(config: pytest.Config) -> None:
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    os.environ.pop("ROS_LOCALHOST_ONLY", None)
    os.environ.setdefault("ROS_DOMAIN_ID", str(_claim_domain_id()))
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
