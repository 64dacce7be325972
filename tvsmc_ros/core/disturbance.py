"""External disturbance τ_d(t) of eq 77, switchable off and scalable.

τ_d = scale * [2 sin t + 0.5 sin(200 π t), cos 2t + 0.5 sin(200 π t)]  [N m], t in s.
The 100 Hz component needs a plant step well below 1 ms (RK4 at 1e-4 s by default).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from tvsmc_ros.core.config import ConfigError, finite
from tvsmc_ros.core.jit import njit


@njit
def eq77(t: float, scale: float) -> tuple[float, float]:
    """Both components of the eq 77 disturbance at time ``t`` [s], times ``scale`` [N m]."""
    hf = 0.5 * math.sin(200.0 * math.pi * t)
    return scale * (2.0 * math.sin(t) + hf), scale * (math.cos(2.0 * t) + hf)


@dataclass(frozen=True)
class Disturbance:
    """The eq 77 disturbance (2 joints) with an on/off switch and a scale factor.

    Attributes
    ----------
    enabled : bool
        False gives τ_d = 0.
    scale : float
        Multiplies eq 77 (1.0 = the paper). Must be finite and >= 0.
    """

    enabled: bool = True
    scale: float = 1.0

    def __post_init__(self) -> None:
        if not isinstance(self.enabled, bool):
            raise ConfigError("disturbance.enabled", self.enabled, "must be true or false")
        if finite("disturbance.scale", self.scale) < 0.0:
            raise ConfigError("disturbance.scale", self.scale, "must be >= 0")

    @property
    def effective_scale(self) -> float:
        """The scale the kernels use (0 when disabled)."""
        return float(self.scale) if self.enabled else 0.0

    def __call__(self, t: float) -> NDArray[np.float64]:
        d1, d2 = eq77(t, self.effective_scale)
        return np.array([d1, d2])
