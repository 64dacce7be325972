"""The controller's reference look-up rule (tvsmc_ros/nodes/reference_lookup.py): exact from the
window that governs the instant, then a Taylor step from the last point, then nothing."""

from __future__ import annotations

import numpy as np
import pytest

from tvsmc_ros.nodes.messages import ReferenceWindow
from tvsmc_ros.nodes.reference_lookup import ReferenceBuffer


def _window(t0_ns: int, points: int = 10) -> ReferenceWindow:
    t = (t0_ns + np.arange(points) * 1_000_000) / 1e9
    q = np.stack([np.sin(t), t * t], axis=1)
    dq = np.stack([np.cos(t), 2 * t], axis=1)
    ddq = np.stack([-np.sin(t), np.full_like(t, 2.0)], axis=1)
    return ReferenceWindow(t0_ns, np.arange(points, dtype=np.int64) * 1_000_000, q, dq, ddq)


def test_reference_lookup_exact_then_taylor_then_none():
    buf = ReferenceBuffer(max_extrapolation_ns=2_000_000)
    assert buf.lookup(0) is None
    buf.add(_window(0))
    buf.add(_window(5_000_000))
    exact = buf.lookup(3_000_000)  # only in the older window
    assert exact is not None and not exact.extrapolated
    assert exact.qd[1] == (0.003) ** 2
    assert buf.lookup(3_000_000, allow_extrapolation=False) is not None
    # 1.5 ms past the last point (14 ms): Taylor from it; exact for the quadratic joint.
    late = buf.lookup(15_500_000)
    assert late is not None and late.extrapolated
    assert late.qd[1] == pytest.approx(0.0155**2, abs=1e-15)
    assert late.dqd[1] == pytest.approx(2 * 0.0155, abs=1e-15)
    assert buf.lookup(15_500_000, allow_extrapolation=False) is None
    assert buf.lookup(16_500_000) is None  # beyond two periods
    assert buf.lookup(2_500_000) is not None and buf.lookup(2_500_000).extrapolated
    buf.add(_window(0, 3))  # a restart (earlier window) drops the newer ones
    assert buf.lookup(9_000_000) is None
