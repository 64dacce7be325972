"""Actuator saturation Γ(τ), element-wise, τ and τmax in N m (Remark 12).

- ``smooth`` (the paper's): Γ = τmax τ / (|τ| + τmax); |Γ| < τmax for every finite τ;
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
    """Γ(τ) for one component [N m]."""
    if code == 0:
        return tau_max * tau / (abs(tau) + tau_max)
    if code == 1:
        return tau_max * math.tanh(tau / tau_max)
    if code == 2:
        return min(max(tau, -tau_max), tau_max)
    return tau
