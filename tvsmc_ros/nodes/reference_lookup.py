"""Reference look-up at a state's stamp from the latest preview windows (controller side).

Exact grid point when a window holds the stamp; else a 2nd-order Taylor expansion from the
latest earlier point when the stamp is at most ``max_extrapolation_ns`` past it:
q_d = q_i + q̇_i Δt + q̈_i Δt²/2, q̇_d = q̇_i + q̈_i Δt, q̈_d = q̈_i (Δt = t - t_i [s]).
The two newest windows are kept, so a state stamped just before a new window's start still
finds its point in the previous one.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from tvsmc_ros.nodes.messages import ReferenceWindow

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class ReferenceSample:
    """q_d [rad], q̇_d [rad/s], q̈_d [rad/s^2] at a stamp, and whether it was extrapolated."""

    qd: FloatArray
    dqd: FloatArray
    ddqd: FloatArray
    extrapolated: bool


class ReferenceBuffer:
    """The newest two preview windows and the look-up rule of the module docstring."""

    def __init__(self, max_extrapolation_ns: int) -> None:
        self.max_extrapolation_ns = int(max_extrapolation_ns)
        self.windows: list[ReferenceWindow] = []

    def add(self, window: ReferenceWindow) -> None:
        """Keep ``window`` as the newest (a window from an earlier time replaces all: restart)."""
        if self.windows and window.t0_ns < self.windows[-1].t0_ns:
            self.windows = []
        self.windows = [*self.windows[-1:], window]

    def lookup(self, t_ns: int, *, allow_extrapolation: bool = True) -> ReferenceSample | None:
        """The reference at ``t_ns`` [ns], or None when no window covers it."""
        for w in reversed(self.windows):
            i = w.index_at(t_ns)
            if i is not None:
                return ReferenceSample(w.q[i], w.dq[i], w.ddq[i], False)
        if not allow_extrapolation:
            return None
        best: tuple[int, ReferenceWindow, int] | None = None
        for w in self.windows:
            i = w.latest_before(t_ns)
            if i is not None:
                t_i = w.t0_ns + int(w.offsets_ns[i])
                if best is None or t_i > best[0]:
                    best = (t_i, w, i)
        if best is None or t_ns - best[0] > self.max_extrapolation_ns:
            return None
        t_i, w, i = best
        dt = (t_ns - t_i) / 1e9
        q, dq, ddq = w.q[i], w.dq[i], w.ddq[i]
        return ReferenceSample(q + dq * dt + 0.5 * ddq * dt * dt, dq + ddq * dt, ddq.copy(), True)
