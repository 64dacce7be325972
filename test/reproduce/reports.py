"""Hand-made stand-ins for :class:`tvsmc_ros.analysis.report.BagReport` in the reproduce tests.

The claims and the Markdown report read only ``metrics`` and ``series`` attributes of an
analysed bag; these carry just those, with defaults of a run that converged within the limit.
"""

from __future__ import annotations

from types import SimpleNamespace
from typing import Any

import numpy as np

H = 1e-3  # sample period [s]


def report(
    *,
    t: np.ndarray | None = None,
    e1: np.ndarray | None = None,
    fields: dict[str, np.ndarray] | None = None,
    **metrics: Any,
) -> Any:
    """A report with ``metrics`` (defaults: converged, within the limit) and a series
    (``t`` [s] from 0 to 3 s at 1 kHz, ``e1`` zero, diagnostics ``fields``)."""
    m: dict[str, Any] = {
        "tf": 1.0,
        "tau_max": 50.0,
        "e1_at_tf": (1e-5, 1e-5),
        "max_e1_after_tf": (1e-4, 1e-4),
        "peak_tau": (40.0, 10.0),
        "chattering_index": (100.0, 100.0),
        "saturated_fraction": (0.0, 0.0),
        "iae": (0.3, 0.3),
        "isv": (10.0, 10.0),
        "settle_time": {1e-2: (0.8, 0.8), 1e-3: (0.9, 0.9)},
    }
    m.update(metrics)
    t = np.arange(0.0, 3.0 + H / 2, H) if t is None else t
    e1 = np.zeros((t.size, 2)) if e1 is None else e1
    series = SimpleNamespace(t=t, t0=0.0, e1=e1, fields=dict(fields or {}))
    return SimpleNamespace(metrics=SimpleNamespace(**m), series=series)
