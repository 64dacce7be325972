"""Shared pieces of the comparison laws (ANFTSMC, AITSMC, computed-torque PD).

- :func:`sig`: sig^r(x) = |x|^r sign(x) (eqs 78, 83), element-wise, for r > 0;
- :func:`unit_vector`: the vector switching direction s/‖s‖ of eq 84, literal or with a
  boundary layer s/(‖s‖ + ϵ);
- :func:`apply_saturation`: Γ(τ) of saturation.py over a torque vector;
- :func:`validate_switching`, :func:`validate_actuator`: the checks every config with a
  switching function (eq 73) or an actuator stage (saturation, τmax) ends with;
- :func:`param`, :class:`MappingConfig`, :func:`per_joint`: config plumbing (field metadata read
  by the ROS controller node, mapping round trip, per-joint gain broadcast).

For r > 0, |x|^r is continuous and equals 0 at x = 0, so sig^r needs no guard there; only
negative exponents would be singular, and the configs refuse them.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, fields
from typing import Any, TypeVar

import numpy as np
from numpy.typing import NDArray

from tvsmc_ros.core.config import ConfigError, in_open_interval, one_of, positive
from tvsmc_ros.core.jit import njit
from tvsmc_ros.core.saturation import SATURATION_FORMS, saturate
from tvsmc_ros.core.switching import SWITCHING_FUNCTIONS

FloatArray = NDArray[np.float64]
C = TypeVar("C", bound="MappingConfig")

#: Forms of the switching direction s/‖s‖ of eq 84.
UNIT_VECTOR_FORMS = ("literal", "boundary_layer")
UNIT_VECTOR_CODES = {"literal": 0, "boundary_layer": 1}


def validate_switching(cfg: Any) -> None:
    """Check (and normalise in place) the ``switching``, ``epsilon`` and ``rho`` fields of a
    frozen config: switching one of SWITCHING_FUNCTIONS, ε > 0, ρ in (0, 1) (eq 73).

    Raises
    ------
    ConfigError
        Naming the field, the value and the rule.
    """
    one_of("switching", cfg.switching, SWITCHING_FUNCTIONS)
    object.__setattr__(cfg, "epsilon", positive("epsilon", cfg.epsilon))
    object.__setattr__(cfg, "rho", in_open_interval("rho", cfg.rho, 0.0, 1.0))


def validate_actuator(cfg: Any) -> None:
    """Check (and normalise in place) the ``saturation`` and ``tau_max`` fields of a frozen
    config: saturation one of SATURATION_FORMS, τmax > 0 [N m].

    Raises
    ------
    ConfigError
        Naming the field, the value and the rule.
    """
    one_of("saturation", cfg.saturation, SATURATION_FORMS)
    object.__setattr__(cfg, "tau_max", positive("tau_max", cfg.tau_max))


def param(
    description: str, unit: str = "", lo: float | None = None, hi: float | None = None
) -> dict[str, Any]:
    """Field metadata used to declare ROS parameters (same keys as TVSMCConfig's).

    Parameters
    ----------
    description : str
        One-line description of the field.
    unit : str, optional
        Physical unit ("" when dimensionless or not numeric).
    lo, hi : float, optional
        Numeric range for the ROS parameter descriptor (None: unbounded).

    Returns
    -------
    dict
        ``{"description", "unit", "min", "max"}``.
    """
    return {"description": description, "unit": unit, "min": lo, "max": hi}


class MappingConfig:
    """Mixin for frozen config dataclasses: build from / export to a plain mapping."""

    @classmethod
    def from_mapping(cls: type[C], values: Mapping[str, Any]) -> C:
        """Build from a mapping of field names; unknown names are refused.

        Raises
        ------
        ConfigError
            On an unknown name or on any invalid value (raised by the dataclass).
        """
        known = {f.name for f in fields(cls)}  # type: ignore[arg-type]
        for key in values:
            if key not in known:
                raise ConfigError(
                    key, values[key], f"unknown option (known: {', '.join(sorted(known))})"
                )
        return cls(**dict(values))

    def to_mapping(self) -> dict[str, Any]:
        """Plain dict of the fields (tuples as lists); ``from_mapping`` inverts it."""
        return {
            k: list(v) if isinstance(v, tuple) else v
            for k, v in asdict(self).items()  # type: ignore[call-overload]
        }


def per_joint(name: str, values: tuple[float, ...], n_joints: int) -> FloatArray:
    """A gain given as one value or one per joint, as an (n,) array.

    Raises
    ------
    ConfigError
        When ``values`` has neither 1 nor ``n_joints`` entries.
    """
    if len(values) == 1:
        return np.full(n_joints, values[0])
    if len(values) != n_joints:
        raise ConfigError(name, list(values), f"must have 1 or {n_joints} entries")
    return np.array(values, dtype=np.float64)


def odd_positive_int(name: str, value: object) -> int:
    """A positive odd integer (bool refused).

    Raises
    ------
    ConfigError
        When ``value`` is not an int, not > 0 or even.
    """
    if isinstance(value, bool) or not isinstance(value, int):
        raise ConfigError(name, value, "must be an integer")
    if value <= 0 or value % 2 == 0:
        raise ConfigError(name, value, "must be a positive odd integer")
    return value


@njit
def sig(x: float, r: float) -> float:
    """sig^r(x) = |x|^r sign(x) for one component (r > 0; 0 at x = 0)."""
    if x == 0.0:
        return 0.0
    if x > 0.0:
        return math.pow(x, r)
    return -math.pow(-x, r)


@njit
def euclidean_norm(x: FloatArray) -> float:
    """‖x‖₂ of a vector."""
    acc = 0.0
    for i in range(x.shape[0]):
        acc += x[i] * x[i]
    return math.sqrt(acc)


@njit
def unit_vector(s: FloatArray, code: int, eps: float) -> FloatArray:
    """Switching direction of eq 84: s/‖s‖ (code 0, zero at s = 0) or s/(‖s‖ + ϵ) (code 1).

    The literal form has norm 1 for every s ≠ 0, however small, so a sampled loop keeps
    switching with full amplitude; the boundary layer makes it linear, gain 1/ϵ, for ‖s‖ ≪ ϵ.
    """
    nrm = euclidean_norm(s)
    out = np.zeros(s.shape[0])
    den = nrm if code == 0 else nrm + eps
    if den > 0.0:
        for i in range(s.shape[0]):
            out[i] = s[i] / den
    return out


@njit
def apply_saturation(tau: FloatArray, code: int, tau_max: float) -> FloatArray:
    """Γ(τ) component-wise (saturation.py codes) [N m]."""
    out = np.empty(tau.shape[0])
    for i in range(tau.shape[0]):
        out[i] = saturate(tau[i], code, tau_max)
    return out


@njit
def computed_torque(M0: FloatArray, h0: FloatArray, v: FloatArray) -> FloatArray:
    """τ = M0 v + h0 with h0 = C0 q̇ + G0 [N m] (v: commanded acceleration [rad/s^2])."""
    nj = v.shape[0]
    tau = np.empty(nj)
    for i in range(nj):
        acc = h0[i]
        for j in range(nj):
            acc += M0[i, j] * v[j]
        tau[i] = acc
    return tau
