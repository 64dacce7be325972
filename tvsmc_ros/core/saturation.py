"""Actuator saturation Γ(τ), element-wise, τ and τmax in N m (Remark 12).

- ``smooth`` (the paper's): Γ = τmax τ / (|τ| + τmax); |Γ| < τmax mathematically; in
  floating point it rounds to τmax once |τ| > ~1e16 τmax, and can round one ulp above it,
  so the result is clamped to [-τmax, τmax] (and |τ| > 1e300, where τmax τ overflows, gives
  ±τmax directly);
- ``tanh``: Γ = τmax tanh(τ / τmax) (Rahimi et al., cited by the paper);
- ``clip``: Γ = clip(τ, -τmax, τmax) (the sign saturation the paper calls non-smooth);
- ``none``: Γ = τ.
τmax > 0 is enforced by the configuration, so |τ| + τmax > 0 and τ/τmax are safe.
"""

from __future__ import annotations

import math

from tvsmc_ros.core.jit import njit

SATURATION_FORMS = ("smooth", "tanh", "clip", "none")
SATURATION_CODES = {"smooth": 0, "tanh": 1, "clip": 2, "none": 3}


@njit
def saturate(tau: float, code: int, tau_max: float) -> float:
    """Γ(τ) for one component.

    Parameters
    ----------
    tau : float
        Law output [N m].
    code : int
        Form: 0 smooth, 1 tanh, 2 clip, 3 none (:data:`SATURATION_CODES`).
    tau_max : float
        Limit τmax > 0 [N m].

    Returns
    -------
    float
        The saturated torque [N m], |Γ| <= τmax for codes 0-2.
    """
    if code == 0:
        if abs(tau) > 1e300:
            # τmax τ would overflow to inf (NaN after the division) for |τ| near 1.8e308;
            # the exact value rounds to ±τmax there anyway. Below 1e300 the printed formula
            # is used unchanged (bit-identical to earlier versions).
            return math.copysign(tau_max, tau)
        out = tau_max * tau / (abs(tau) + tau_max)
        # for |τ| >> τmax the two roundings can give τmax (1 + 2^-52): clamp that ulp away
        # (a no-op everywhere else, so results below the limit are unchanged)
        return min(max(out, -tau_max), tau_max)
    if code == 1:
        return tau_max * math.tanh(tau / tau_max)
    if code == 2:
        return min(max(tau, -tau_max), tau_max)
    return tau
