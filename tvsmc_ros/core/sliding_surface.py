"""Time-varying sliding surface (eqs 8-9, 14) with the regularised horizon.

s = e2 + n e1 / T(t) - z(t),   z(t) = A ((tf - t)/tf)^p for t <= tf, 0 after  (eqs 8-9)
A = e2(t0) + n e1(t0) / T(t0)                                                (eq 14, general)

All times are measured from the manoeuvre start ``t0`` (``t_rel = t - t0``).

Regularisation (NOTES.md "At and after tf"): the printed law divides by tf - t, which is zero
at tf and negative after it (the surface then has a negative gain and the arm diverges). We use
T(t) = max(tf - t_rel, δ) with δ > 0, so the surface becomes the linear s = e2 + (n/δ) e1 from
tf - δ on. The equivalent control uses the matching derivative
d/dt (n e1 / T) = n e2 / T + χ n e1 / T^2, χ = 1 while tf - t_rel > δ and 0 after (T constant):
the law stays consistent with the surface it keeps at zero. T >= δ > 0 always, so no division
by zero can occur for any t.
"""

from __future__ import annotations

from tvsmc_ros.core.jit import njit


@njit
def regularised_horizon(t_rel: float, tf: float, delta: float) -> tuple[float, float]:
    """(T, χ): T = max(tf - t_rel, δ) [s]; χ = 1.0 while tf - t_rel > δ, else 0.0."""
    r = tf - t_rel
    if r > delta:
        return r, 1.0
    return delta, 0.0


@njit
def forcing_profile(t_rel: float, tf: float, p: float) -> tuple[float, float]:
    """(φ, φ') with z = A φ and ż = A φ': φ = ((tf - t_rel)/tf)^p before tf, 0 after.

    φ' = -(p/tf) ((tf - t_rel)/tf)^(p-1). p >= 1 is enforced by the configuration, so φ' is
    bounded (it is 0 at tf for p > 1 and -1/tf for p = 1).
    """
    if t_rel >= tf:
        return 0.0, 0.0
    x = (tf - t_rel) / tf
    if t_rel <= 0.0:
        x = 1.0
    return x**p, -(p / tf) * x ** (p - 1.0)


@njit
def forcing_coefficient(e1_i: float, e2_i: float, n: float, tf: float, delta: float) -> float:
    """A_i of eq 14 for one joint, with T(t0) = max(tf, δ) so that s(t0) = 0 exactly."""
    T0 = tf if tf > delta else delta
    return e2_i + n * e1_i / T0
