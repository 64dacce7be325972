"""The 2-link arm of section 3 vectorised across R independent runs (batched plant).

Every function here operates on (R,) arrays, one entry per run, with one array operation per
term for all runs; per-run parameters (masses, inertias, lengths) are rows of a constants
array. The arithmetic is the one of the scalar kernels
:func:`~tvsmc_ros.core.models.two_link_terms`, :func:`~tvsmc_ros.core.models.two_link_accel`
and :func:`~tvsmc_ros.core.integrators.rk4_two_link`, operation for operation and in the same
order, so run r of a batch follows the trajectory of the scalar plant with the parameters of
run r (``test_batch.py`` checks it against ``simulate``).

Parameter-only subexpressions of eq 74 (e.g. ``(m1 + m2) L1 L1``, ``m2 L2 L2``) are computed once
per batch by :func:`arm_constants`; they are the same IEEE values the scalar kernel computes at
every call, so hoisting them does not change a bit.

With numba active (``TVSMC_JIT`` != 0) the RK4 is a compiled loop over runs
(:func:`batch_rk4_loop`: no temporaries, the disturbance computed once per stage time for all
runs, about 3x faster than the array form at R = 1000); without numba it is the numpy array
form (:func:`batch_rk4_arrays`). :data:`batch_rk4` is the one in use. The array kernels
:func:`batch_terms` and :func:`batch_accel` are plain numpy in both cases.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from tvsmc_ros.core.jit import JIT_ENABLED, njit

FloatArray = NDArray[np.float64]

#: Rows of :func:`arm_constants`.
CONSTANT_ROWS = ("m11c", "a", "b", "J1", "J2", "g", "g1c", "g12c", "g2c")


def arm_constants(params: FloatArray) -> FloatArray:
    """Parameter-only subexpressions of eq 74 for one arm (8,) or R arms (R, 8).

    Parameters
    ----------
    params : ndarray, shape (8,) or (R, 8)
        Packed parameters ``[m1, m2, L1, L2, J1, J2, g, gx]`` as
        :meth:`~tvsmc_ros.core.models.TwoLinkParams.as_array` gives them
        (kg, kg, m, m, kg m^2, kg m^2, m/s^2, gravity-form flag).

    Returns
    -------
    ndarray, shape (9,) or (9, R)
        Rows in the order of :data:`CONSTANT_ROWS`: (m1 + m2) L1 L1 [kg m^2], m2 L2 L2 [kg m^2],
        m2 L1 L2 [kg m^2], J1, J2 [kg m^2], g [m/s^2], (m1 + m2) L1 [kg m], m2 L2 [kg m],
        g m2 L2 [N m]. Rows are contiguous (one (R,) array per constant).
    """
    p = np.asarray(params, dtype=np.float64)
    m1, m2, L1, L2, J1, J2, g = (p[..., i] for i in range(7))
    rows = [
        (m1 + m2) * L1 * L1,
        m2 * L2 * L2,
        m2 * L1 * L2,
        J1,
        J2,
        g,
        (m1 + m2) * L1,
        m2 * L2,
        g * m2 * L2,
    ]
    return np.ascontiguousarray(np.stack(rows, axis=0))


def batch_terms(
    c: FloatArray,
    physical: bool,
    q1: FloatArray,
    q2: FloatArray,
    dq1: FloatArray,
    dq2: FloatArray,
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
    """(m11, m12, m22, b1, b2) of eq 74 for every run, b = C q̇ + G [kg m^2, N m].

    Parameters
    ----------
    c : ndarray, shape (9,) or (9, R)
        :func:`arm_constants` of one arm (shared by all runs, e.g. the nominal model M0) or
        of one arm per run.
    physical : bool
        Gravity form: True uses cos q1 in g1 (physical), False cos q2 (as printed).
    q1, q2 : ndarray, shape (R,)
        Joint angles [rad].
    dq1, dq2 : ndarray, shape (R,)
        Joint velocities [rad/s].
    """
    c2 = np.cos(q2)
    m11 = c[0] + c[1] + 2.0 * c[2] * c2 + c[3]
    m12 = c[1] + c[2] * c2
    m22 = c[1] + c[4]
    h = c[2] * np.sin(q2)
    cx = np.cos(q1) if physical else c2  # printed form: cos qx = cos q2, already computed
    c12 = np.cos(q1 + q2)
    b1 = -h * (2.0 * dq1 * dq2 + dq2 * dq2) + c[5] * (c[6] * cx + c[7] * c12)
    b2 = h * dq1 * dq1 + c[8] * c12
    return m11, m12, m22, b1, b2


def batch_accel(
    c: FloatArray,
    physical: bool,
    q1: FloatArray,
    q2: FloatArray,
    dq1: FloatArray,
    dq2: FloatArray,
    u1: FloatArray,
    u2: FloatArray,
) -> tuple[FloatArray, FloatArray]:
    """q̈ [rad/s^2] of every run under total torque u = applied + disturbance [N m].

    Same operations as :func:`~tvsmc_ros.core.models.two_link_accel`; det M >= J1 J2 > 0.
    """
    m11, m12, m22, b1, b2 = batch_terms(c, physical, q1, q2, dq1, dq2)
    r1 = u1 - b1
    r2 = u2 - b2
    det = m11 * m22 - m12 * m12
    return (m22 * r1 - m12 * r2) / det, (m11 * r2 - m12 * r1) / det


@njit
def eq77_unit(t: float) -> tuple[float, float]:
    """The bracket of eq 77 at ``t`` [s] (scale 1) [N m].

    ``scale * eq77_unit(t)`` equals :func:`~tvsmc_ros.core.disturbance.eq77` ``(t, scale)``
    bit for bit: the scalar kernel multiplies the same bracket by the scale last.
    """
    hf = 0.5 * math.sin(200.0 * math.pi * t)
    return 2.0 * math.sin(t) + hf, math.cos(2.0 * t) + hf


def batch_rk4_arrays(
    c: FloatArray,
    physical: bool,
    dist_scale: FloatArray,
    q1: FloatArray,
    q2: FloatArray,
    w1: FloatArray,
    w2: FloatArray,
    t_ns: int,
    dt_ns: int,
    n_sub: int,
    tau1: FloatArray,
    tau2: FloatArray,
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Advance every run by ``n_sub`` RK4 steps of ``dt_ns`` [ns] from ``t_ns`` [ns] (numpy).

    One array operation per term for all runs (the path without numba).

    Parameters
    ----------
    c : ndarray, shape (9, R)
        :func:`arm_constants` of each run's true plant.
    physical : bool
        Gravity form (True: cos q1 in g1).
    dist_scale : ndarray, shape (R,)
        Scale of the eq 77 disturbance per run (0: none).
    q1, q2, w1, w2 : ndarray, shape (R,)
        State: joint angles [rad] and velocities [rad/s].
    t_ns, dt_ns, n_sub : int
        Interval start [ns], RK4 step [ns] and number of steps.
    tau1, tau2 : ndarray, shape (R,)
        Applied torque [N m], held constant (zero-order hold).

    Returns
    -------
    tuple of ndarray
        New (q1, q2, w1, w2), fresh arrays.
    """
    h = dt_ns / 1e9
    hh = 0.5 * h
    h6 = h / 6.0
    for j in range(n_sub):
        t = (t_ns + j * dt_ns) / 1e9
        tm = t + 0.5 * h
        te = (t_ns + (j + 1) * dt_ns) / 1e9
        e1, e2 = eq77_unit(t)
        a1, a2 = batch_accel(
            c, physical, q1, q2, w1, w2, tau1 + dist_scale * e1, tau2 + dist_scale * e2
        )
        k1q1, k1q2, k1w1, k1w2 = w1, w2, a1, a2
        e1, e2 = eq77_unit(tm)
        d1 = dist_scale * e1
        d2 = dist_scale * e2
        k2q1 = w1 + hh * k1w1
        k2q2 = w2 + hh * k1w2
        a1, a2 = batch_accel(
            c, physical, q1 + hh * k1q1, q2 + hh * k1q2, k2q1, k2q2, tau1 + d1, tau2 + d2
        )
        k2w1, k2w2 = a1, a2
        k3q1 = w1 + hh * k2w1
        k3q2 = w2 + hh * k2w2
        a1, a2 = batch_accel(
            c, physical, q1 + hh * k2q1, q2 + hh * k2q2, k3q1, k3q2, tau1 + d1, tau2 + d2
        )
        k3w1, k3w2 = a1, a2
        e1, e2 = eq77_unit(te)
        k4q1 = w1 + h * k3w1
        k4q2 = w2 + h * k3w2
        a1, a2 = batch_accel(
            c,
            physical,
            q1 + h * k3q1,
            q2 + h * k3q2,
            k4q1,
            k4q2,
            tau1 + dist_scale * e1,
            tau2 + dist_scale * e2,
        )
        k4w1, k4w2 = a1, a2
        q1 = q1 + h6 * (k1q1 + 2.0 * k2q1 + 2.0 * k3q1 + k4q1)
        q2 = q2 + h6 * (k1q2 + 2.0 * k2q2 + 2.0 * k3q2 + k4q2)
        w1 = w1 + h6 * (k1w1 + 2.0 * k2w1 + 2.0 * k3w1 + k4w1)
        w2 = w2 + h6 * (k1w2 + 2.0 * k2w2 + 2.0 * k3w2 + k4w2)
    return q1, q2, w1, w2


@njit
def _accel_run(
    c: FloatArray,
    r: int,
    physical: bool,
    q1: float,
    q2: float,
    dq1: float,
    dq2: float,
    u1: float,
    u2: float,
) -> tuple[float, float]:
    """q̈ of run ``r`` (scalar form of :func:`batch_accel`, same operations)."""
    c2 = math.cos(q2)
    m11 = c[0, r] + c[1, r] + 2.0 * c[2, r] * c2 + c[3, r]
    m12 = c[1, r] + c[2, r] * c2
    m22 = c[1, r] + c[4, r]
    h = c[2, r] * math.sin(q2)
    cx = math.cos(q1) if physical else c2
    c12 = math.cos(q1 + q2)
    b1 = -h * (2.0 * dq1 * dq2 + dq2 * dq2) + c[5, r] * (c[6, r] * cx + c[7, r] * c12)
    b2 = h * dq1 * dq1 + c[8, r] * c12
    r1 = u1 - b1
    r2 = u2 - b2
    det = m11 * m22 - m12 * m12
    return (m22 * r1 - m12 * r2) / det, (m11 * r2 - m12 * r1) / det


@njit
def batch_rk4_loop(
    c: FloatArray,
    physical: bool,
    dist_scale: FloatArray,
    q1: FloatArray,
    q2: FloatArray,
    w1: FloatArray,
    w2: FloatArray,
    t_ns: int,
    dt_ns: int,
    n_sub: int,
    tau1: FloatArray,
    tau2: FloatArray,
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Same as :func:`batch_rk4_arrays` as a compiled loop over runs (the numba path).

    The eq 77 brackets of the 3 stage times of every substep are computed once for all runs;
    each run then performs the scalar operations of
    :func:`~tvsmc_ros.core.integrators.rk4_two_link` without temporaries.
    """
    R = q1.shape[0]
    h = dt_ns / 1e9
    hh = 0.5 * h
    h6 = h / 6.0
    dist = np.empty((n_sub, 6))
    for j in range(n_sub):
        t = (t_ns + j * dt_ns) / 1e9
        tm = t + 0.5 * h
        te = (t_ns + (j + 1) * dt_ns) / 1e9
        dist[j, 0], dist[j, 1] = eq77_unit(t)
        dist[j, 2], dist[j, 3] = eq77_unit(tm)
        dist[j, 4], dist[j, 5] = eq77_unit(te)
    o1 = np.empty(R)
    o2 = np.empty(R)
    o3 = np.empty(R)
    o4 = np.empty(R)
    for r in range(R):
        a = q1[r]
        b = q2[r]
        v = w1[r]
        w = w2[r]
        sc = dist_scale[r]
        u1 = tau1[r]
        u2 = tau2[r]
        for j in range(n_sub):
            k1w1, k1w2 = _accel_run(
                c, r, physical, a, b, v, w, u1 + sc * dist[j, 0], u2 + sc * dist[j, 1]
            )
            d1 = sc * dist[j, 2]
            d2 = sc * dist[j, 3]
            k2q1 = v + hh * k1w1
            k2q2 = w + hh * k1w2
            k2w1, k2w2 = _accel_run(
                c, r, physical, a + hh * v, b + hh * w, k2q1, k2q2, u1 + d1, u2 + d2
            )
            k3q1 = v + hh * k2w1
            k3q2 = w + hh * k2w2
            k3w1, k3w2 = _accel_run(
                c, r, physical, a + hh * k2q1, b + hh * k2q2, k3q1, k3q2, u1 + d1, u2 + d2
            )
            k4q1 = v + h * k3w1
            k4q2 = w + h * k3w2
            k4w1, k4w2 = _accel_run(
                c,
                r,
                physical,
                a + h * k3q1,
                b + h * k3q2,
                k4q1,
                k4q2,
                u1 + sc * dist[j, 4],
                u2 + sc * dist[j, 5],
            )
            a_n = a + h6 * (v + 2.0 * k2q1 + 2.0 * k3q1 + k4q1)
            b_n = b + h6 * (w + 2.0 * k2q2 + 2.0 * k3q2 + k4q2)
            v = v + h6 * (k1w1 + 2.0 * k2w1 + 2.0 * k3w1 + k4w1)
            w = w + h6 * (k1w2 + 2.0 * k2w2 + 2.0 * k3w2 + k4w2)
            a = a_n
            b = b_n
        o1[r] = a
        o2[r] = b
        o3[r] = v
        o4[r] = w
    return o1, o2, o3, o4


#: The batched RK4 used by the batch loop: the compiled loop over runs when numba is active,
#: else the numpy array form (same operations, same results).
batch_rk4 = batch_rk4_loop if JIT_ENABLED else batch_rk4_arrays
