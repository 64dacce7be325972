"""Optional numba acceleration of the hot kernels.

The kernels in this package are plain Python/numpy written in the subset numba compiles. When
numba is importable and ``TVSMC_JIT`` is not ``0``, :func:`njit` compiles them (with an on-disk
cache); otherwise it returns the function unchanged, so the package runs and passes its tests
without numba. Both paths execute the same floating-point operations in the same order.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from typing import Any, TypeVar

F = TypeVar("F", bound=Callable[..., Any])


def _load_numba() -> Any:
    if os.environ.get("TVSMC_JIT", "1").strip().lower() in ("0", "false", "off", "no"):
        return None
    try:
        import numba
    except ImportError:
        return None
    return numba


_NUMBA = _load_numba()

#: True when the kernels are compiled by numba in this process.
JIT_ENABLED: bool = _NUMBA is not None


def njit(fn: F) -> F:
    """Compile ``fn`` with ``numba.njit(cache=True)`` when available, else return it as is."""
    if _NUMBA is None:
        return fn
    return _NUMBA.njit(cache=True, fastmath=False, error_model="numpy")(fn)  # type: ignore[no-any-return]
