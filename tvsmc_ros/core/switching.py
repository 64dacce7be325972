"""Switching functions sw(s) of the sliding-mode laws, element-wise.

- ``sign``: sign(s) (the printed laws, eqs 54/59; chatters when sampled);
- ``fsat`` (eq 73, Remark 11): sign(s) if |s| > ε, else sign(s) |s|^ρ / ε^ρ, 0 < ρ < 1.
  The paper writes ‖s‖; we apply it per component (NOTES.md), which keeps each joint's switching
  action independent. ε and ρ are not given in the paper: defaults ε = 0.1, ρ = 0.7.
"""

from __future__ import annotations

import math

from tvsmc_ros.core.jit import njit

SWITCHING_FUNCTIONS = ("sign", "fsat")
SWITCHING_CODES = {"sign": 0, "fsat": 1}


@njit
def switch(s: float, code: int, eps: float, rho: float) -> float:
    """sw(s) for one component (``code`` 0 = sign, 1 = fsat)."""
    if s == 0.0:
        return 0.0
    sg = 1.0 if s > 0.0 else -1.0
    if code == 0:
        return sg
    a = abs(s)
    if a > eps:
        return sg
    return sg * math.pow(a / eps, rho)
