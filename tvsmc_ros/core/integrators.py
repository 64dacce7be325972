"""Fixed-step classical Runge-Kutta (RK4) integration of the arm, torque held constant (ZOH).

Substep j of an interval starting at ``t_ns`` begins at ``(t_ns + j*dt_ns)/1e9`` s; the
disturbance is evaluated at the RK4 stage times. The 2-link kernel and the generic path perform
the same stages; the generic path serves any :class:`~tvsmc_ros.core.models.RobotModel`.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from tvsmc_ros.core.disturbance import eq77
from tvsmc_ros.core.jit import njit
from tvsmc_ros.core.models import two_link_accel

FloatArray = NDArray[np.float64]


@njit
def rk4_two_link(
    prm: FloatArray,
    dist_scale: float,
    x: FloatArray,
    t_ns: int,
    dt_ns: int,
    n_sub: int,
    tau1: float,
    tau2: float,
) -> FloatArray:
    """Advance the 2-link arm state x = [q1, q2, q̇1, q̇2] by ``n_sub`` RK4 steps of ``dt_ns``.

    ``tau`` [N m] is held constant; the eq 77 disturbance (times ``dist_scale``) is added.
    Returns a new state array.
    """
    q1 = x[0]
    q2 = x[1]
    w1 = x[2]
    w2 = x[3]
    h = dt_ns / 1e9
    for j in range(n_sub):
        t = (t_ns + j * dt_ns) / 1e9
        tm = t + 0.5 * h
        te = (t_ns + (j + 1) * dt_ns) / 1e9
        d1, d2 = eq77(t, dist_scale)
        a1, a2 = two_link_accel(prm, q1, q2, w1, w2, tau1 + d1, tau2 + d2)
        k1q1, k1q2, k1w1, k1w2 = w1, w2, a1, a2
        d1, d2 = eq77(tm, dist_scale)
        a1, a2 = two_link_accel(
            prm,
            q1 + 0.5 * h * k1q1,
            q2 + 0.5 * h * k1q2,
            w1 + 0.5 * h * k1w1,
            w2 + 0.5 * h * k1w2,
            tau1 + d1,
            tau2 + d2,
        )
        k2q1, k2q2, k2w1, k2w2 = w1 + 0.5 * h * k1w1, w2 + 0.5 * h * k1w2, a1, a2
        a1, a2 = two_link_accel(
            prm,
            q1 + 0.5 * h * k2q1,
            q2 + 0.5 * h * k2q2,
            w1 + 0.5 * h * k2w1,
            w2 + 0.5 * h * k2w2,
            tau1 + d1,
            tau2 + d2,
        )
        k3q1, k3q2, k3w1, k3w2 = w1 + 0.5 * h * k2w1, w2 + 0.5 * h * k2w2, a1, a2
        d1, d2 = eq77(te, dist_scale)
        a1, a2 = two_link_accel(
            prm,
            q1 + h * k3q1,
            q2 + h * k3q2,
            w1 + h * k3w1,
            w2 + h * k3w2,
            tau1 + d1,
            tau2 + d2,
        )
        k4q1, k4q2, k4w1, k4w2 = w1 + h * k3w1, w2 + h * k3w2, a1, a2
        q1 = q1 + (h / 6.0) * (k1q1 + 2.0 * k2q1 + 2.0 * k3q1 + k4q1)
        q2 = q2 + (h / 6.0) * (k1q2 + 2.0 * k2q2 + 2.0 * k3q2 + k4q2)
        w1 = w1 + (h / 6.0) * (k1w1 + 2.0 * k2w1 + 2.0 * k3w1 + k4w1)
        w2 = w2 + (h / 6.0) * (k1w2 + 2.0 * k2w2 + 2.0 * k3w2 + k4w2)
    out = np.empty(4)
    out[0] = q1
    out[1] = q2
    out[2] = w1
    out[3] = w2
    return out


def rk4_generic(
    accel: Callable[[FloatArray, FloatArray, FloatArray], FloatArray],
    disturbance: Callable[[float], FloatArray],
    q: FloatArray,
    dq: FloatArray,
    t_ns: int,
    dt_ns: int,
    n_sub: int,
    tau: FloatArray,
) -> tuple[FloatArray, FloatArray]:
    """Same RK4 as :func:`rk4_two_link` for any model: ``accel(q, q̇, total torque)``."""
    h = dt_ns / 1e9
    for j in range(n_sub):
        t = (t_ns + j * dt_ns) / 1e9
        tm = t + 0.5 * h
        te = (t_ns + (j + 1) * dt_ns) / 1e9
        dm = disturbance(tm)
        k1q, k1w = dq, accel(q, dq, tau + disturbance(t))
        k2q = dq + 0.5 * h * k1w
        k2w = accel(q + 0.5 * h * k1q, k2q, tau + dm)
        k3q = dq + 0.5 * h * k2w
        k3w = accel(q + 0.5 * h * k2q, k3q, tau + dm)
        k4q = dq + h * k3w
        k4w = accel(q + h * k3q, k4q, tau + disturbance(te))
        q = q + (h / 6.0) * (k1q + 2.0 * k2q + 2.0 * k3q + k4q)
        dq = dq + (h / 6.0) * (k1w + 2.0 * k2w + 2.0 * k3w + k4w)
    return q, dq
