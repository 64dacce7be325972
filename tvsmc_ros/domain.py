"""DDS hygiene for runs started by this package (ROS-free).

Every run started by ``tvsmc`` keeps discovery on this machine unless the user has chosen
otherwise (``ROS_AUTOMATIC_DISCOVERY_RANGE`` already set), and gets a ``ROS_DOMAIN_ID`` of its
own: the first id in 1..101 (ids whose ports never collide with Linux ephemeral ports) that no
other ``tvsmc`` run or test session on this machine holds, claimed with an exclusive ``flock``
for the life of the process.
"""

from __future__ import annotations

import fcntl
import os
import tempfile
from collections.abc import MutableMapping
from pathlib import Path
from typing import IO

_LOCK_DIR = Path(os.environ.get("TMPDIR", tempfile.gettempdir())) / "tvsmc_ros_domain_locks"
_held: dict[int, IO[str]] = {}


def claim_domain_id(start: int | None = None) -> int:
    """Claim a free domain id in 1..101 for this process (held until it exits or releases)."""
    _LOCK_DIR.mkdir(parents=True, exist_ok=True)
    first = (os.getpid() if start is None else start) % 101
    for i in range(101):
        domain = 1 + (first + i) % 101
        if domain in _held:
            continue
        fh = open(_LOCK_DIR / f"{domain}.lock", "w")  # noqa: SIM115 - held while claimed
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            fh.close()
            continue
        _held[domain] = fh
        return domain
    raise RuntimeError("no free ROS_DOMAIN_ID in 1..101 on this machine")


def release_domain_id(domain: int) -> None:
    """Give back a claimed id."""
    fh = _held.pop(domain, None)
    if fh is not None:
        fh.close()


def localhost_env(env: MutableMapping[str, str], *, own_domain: bool = True) -> int:
    """Make ``env`` keep DDS on this machine; claim a domain id unless one is set. Returns it."""
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    if own_domain and not env.get("ROS_DOMAIN_ID"):
        env["ROS_DOMAIN_ID"] = str(claim_domain_id())
    return int(env.get("ROS_DOMAIN_ID", "0"))
