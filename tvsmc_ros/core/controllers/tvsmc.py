"""RTVSMC (Theorem 4, eqs 51-55) and ATVSMC (Theorem 5, eqs 56-63).

τ = M0 [ q̈d - n e2/T - χ n e1/T² + ż - K s - (Δ + η) sw(s) ] + C0 q̇ + G0      (52-54, 57-59)
Δ  = ‖M0⁻¹‖ (d0 + d1 ‖q‖ + d2 ‖q̇‖²)        (55, RTVSMC: known bounds d)
Δ̂  = ‖M0⁻¹‖ (d̂0 + d̂1 ‖q‖ + d̂2 ‖q̇‖²)       (60, ATVSMC)
d̂i' = λi ‖M0⁻¹‖ |s|₁ φi, φ = [1, ‖q‖, ‖q̇‖²]   (61-63)

T, χ: regularised horizon (sliding_surface.py). ‖M0⁻¹‖ is the spectral norm (1/λmin(M0), M0
symmetric positive definite) or the Frobenius norm (``inverse_norm``). |s|₁ is the 1-norm
(Lemma 1). τ_cmd = Γ(τ) with the configured saturation (saturation.py).

Discretisation of the adaptive law (explicit Euler, left point): the rate computed at sample k
is applied over the interval to sample k+1, d̂(k+1) = d̂(k) + min(t(k+1) - t(k), adapt_dt_max)
rate(k); the torque at sample k uses d̂(k). Rates are >= 0, so d̂ never decreases; an optional
``d_hat_max`` caps it (inf by default, as in the paper).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field, fields
from typing import Any

import numpy as np
from numpy.typing import NDArray

from tvsmc_ros.core.config import (
    ConfigError,
    finite,
    in_half_open,
    in_open_interval,
    one_of,
    positive,
    vector,
)
from tvsmc_ros.core.controllers.base import Controller, ControllerOutput
from tvsmc_ros.core.jit import njit
from tvsmc_ros.core.models import RobotModel
from tvsmc_ros.core.saturation import SATURATION_CODES, SATURATION_FORMS, saturate
from tvsmc_ros.core.sliding_surface import (
    forcing_coefficient,
    forcing_profile,
    regularised_horizon,
)
from tvsmc_ros.core.switching import SWITCHING_CODES, SWITCHING_FUNCTIONS, switch

FloatArray = NDArray[np.float64]
INVERSE_NORMS = ("spectral", "frobenius")


def _p(description: str, unit: str = "", lo: float | None = None, hi: float | None = None) -> Any:
    """Field metadata used to declare ROS parameters (description, unit, numeric range)."""
    return {"description": description, "unit": unit, "min": lo, "max": hi}


@dataclass(frozen=True)
class TVSMCConfig:
    """Gains and options of RTVSMC/ATVSMC; defaults are the paper's section 3 values.

    Validation happens at construction: a bad value raises :class:`ConfigError` naming the
    field, the value and the rule. ``p <= n - 1`` is refused (Theorem 1 assumes p > n - 1;
    p = n - 1 makes eq 11-12 singular), and so is p < 1 (ż would be unbounded at tf).
    """

    tf: float = field(default=1.0, metadata=_p("prescribed convergence time after t0", "s", 0.0))
    n: float = field(default=5.0, metadata=_p("surface exponent n (> 1)", "", 1.0))
    p: float = field(default=5.0, metadata=_p("forcing-term exponent p (> n-1, >= 1)", "", 1.0))
    delta: float = field(
        default=0.01, metadata=_p("regularisation δ of 1/(tf-t): T = max(tf-t, δ)", "s", 0.0, 1.0)
    )
    K: tuple[float, ...] = field(
        default=(120.0,), metadata=_p("diagonal gain K (one value or one per joint)", "1/s", 0.0)
    )
    eta: float = field(default=0.5, metadata=_p("switching margin η", "rad/s^2", 0.0))
    d_bounds: tuple[float, ...] = field(
        default=(9.5, 2.2, 2.8),
        metadata=_p("RTVSMC uncertainty bounds d0, d1, d2 (eq 47)", "N m, N m/rad, N m s^2/rad^2",
                    0.0),
    )
    lambda_gains: tuple[float, ...] = field(
        default=(0.01, 0.01, 0.01), metadata=_p("ATVSMC adaptation gains λ0..λ2 (eqs 61-63)", "", 0.0)
    )
    d_hat_init: tuple[float, ...] = field(
        default=(0.0, 0.0, 0.0), metadata=_p("ATVSMC initial estimates d̂0..d̂2", "", 0.0)
    )
    d_hat_max: float = field(
        default=math.inf, metadata=_p("cap on each d̂i (inf: none, as in the paper)", "", 0.0)
    )
    adapt_dt_max: float = field(
        default=0.05, metadata=_p("longest interval one adaptation step integrates", "s", 0.0)
    )
    switching: str = field(default="fsat", metadata=_p("switching function: sign or fsat"))
    epsilon: float = field(default=0.1, metadata=_p("fsat boundary ε (eq 73)", "rad/s", 0.0))
    rho: float = field(default=0.7, metadata=_p("fsat exponent ρ in (0, 1) (eq 73)", "", 0.0, 1.0))
    saturation: str = field(
        default="smooth", metadata=_p("actuator saturation: smooth, tanh, clip or none")
    )
    tau_max: float = field(default=50.0, metadata=_p("torque limit τmax", "N m", 0.0))
    inverse_norm: str = field(
        default="spectral", metadata=_p("matrix norm of M0⁻¹ in Δ: spectral or frobenius")
    )

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "tf", positive("tf", self.tf))
        n = finite("n", self.n)
        if n <= 1.0:
            raise ConfigError("n", self.n, "must be > 1 (Theorem 1)")
        set_(self, "n", n)
        p = finite("p", self.p)
        if p <= n - 1.0:
            raise ConfigError("p", self.p, f"must be > n - 1 = {n - 1.0:g} (Theorem 1)")
        if p < 1.0:
            raise ConfigError("p", self.p, "must be >= 1 (ż unbounded at tf otherwise)")
        set_(self, "p", p)
        set_(self, "delta", in_half_open("delta", self.delta, 0.0, 1.0))
        set_(self, "K", vector("K", self.K, minimum=0.0, strict=True))
        set_(self, "eta", positive("eta", self.eta))
        set_(self, "d_bounds", vector("d_bounds", self.d_bounds, length=3, minimum=0.0))
        set_(self, "lambda_gains", vector("lambda_gains", self.lambda_gains, length=3, minimum=0.0))
        set_(self, "d_hat_init", vector("d_hat_init", self.d_hat_init, length=3, minimum=0.0))
        dmax = self.d_hat_max
        if isinstance(dmax, bool) or not isinstance(dmax, (int, float)) or math.isnan(dmax):
            raise ConfigError("d_hat_max", dmax, "must be a number > 0 (inf for none)")
        if dmax <= 0:
            raise ConfigError("d_hat_max", dmax, "must be > 0 (inf for none)")
        set_(self, "d_hat_max", float(dmax))
        set_(self, "adapt_dt_max", positive("adapt_dt_max", self.adapt_dt_max))
        one_of("switching", self.switching, SWITCHING_FUNCTIONS)
        set_(self, "epsilon", positive("epsilon", self.epsilon))
        set_(self, "rho", in_open_interval("rho", self.rho, 0.0, 1.0))
        one_of("saturation", self.saturation, SATURATION_FORMS)
        set_(self, "tau_max", positive("tau_max", self.tau_max))
        one_of("inverse_norm", self.inverse_norm, INVERSE_NORMS)

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any]) -> TVSMCConfig:
        """Build from a mapping of field names; unknown names are refused."""
        known = {f.name for f in fields(cls)}
        for key in values:
            if key not in known:
                raise ConfigError(key, values[key], f"unknown option (known: {', '.join(sorted(known))})")
        return cls(**dict(values))

    def to_mapping(self) -> dict[str, Any]:
        """Plain dict of the fields (tuples as lists)."""
        return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(self).items()}

    def gain_vector(self, n_joints: int) -> FloatArray:
        """K as an (n,) array (a single value is broadcast)."""
        if len(self.K) == 1:
            return np.full(n_joints, self.K[0])
        if len(self.K) != n_joints:
            raise ConfigError("K", list(self.K), f"must have 1 or {n_joints} entries")
        return np.array(self.K)


@njit
def inverse_norm_spd(M: FloatArray, code: int) -> float:
    """‖M⁻¹‖ of a symmetric positive-definite M: spectral (code 0) or Frobenius (code 1)."""
    nj = M.shape[0]
    if nj == 2:
        a = M[0, 0]
        b = M[0, 1]
        c = M[1, 1]
        det = a * c - b * b
        if code == 0:
            lam_min = 0.5 * (a + c) - math.sqrt(0.25 * (a - c) * (a - c) + b * b)
            return 1.0 / lam_min
        return math.sqrt(a * a + 2.0 * b * b + c * c) / det
    if code == 0:
        return 1.0 / np.linalg.eigvalsh(M)[0]
    return math.sqrt(np.sum(np.linalg.inv(M) ** 2))


@njit
def tvsmc_kernel(
    M0: FloatArray,
    h0: FloatArray,
    q: FloatArray,
    dq: FloatArray,
    e1: FloatArray,
    e2: FloatArray,
    ddqd: FloatArray,
    A: FloatArray,
    K: FloatArray,
    bounds: FloatArray,
    t_rel: float,
    tf: float,
    n: float,
    p: float,
    delta: float,
    eta: float,
    sw_code: int,
    eps: float,
    rho: float,
    sat_code: int,
    tau_max: float,
    norm_code: int,
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, float, float, float, float, float]:
    """The TVSMC law for any joint count; returns (τ_unsat, τ_cmd, s, z, Δ, ‖M0⁻¹‖, ‖q‖,
    ‖q̇‖², |s|₁)."""
    nj = e1.shape[0]
    T, chi = regularised_horizon(t_rel, tf, delta)
    phi, dphi = forcing_profile(t_rel, tf, p)
    minv = inverse_norm_spd(M0, norm_code)
    qn = 0.0
    dqn2 = 0.0
    for i in range(nj):
        qn += q[i] * q[i]
        dqn2 += dq[i] * dq[i]
    qn = math.sqrt(qn)
    gain = minv * (bounds[0] + bounds[1] * qn + bounds[2] * dqn2)
    s = np.empty(nj)
    z = np.empty(nj)
    v = np.empty(nj)
    s1 = 0.0
    for i in range(nj):
        z[i] = A[i] * phi
        s[i] = e2[i] + n * e1[i] / T - z[i]
        s1 += abs(s[i])
        v[i] = (
            ddqd[i] - n * e2[i] / T - chi * n * e1[i] / (T * T) + A[i] * dphi
            - K[i] * s[i] - (gain + eta) * switch(s[i], sw_code, eps, rho)
        )
    tau = np.empty(nj)
    cmd = np.empty(nj)
    for i in range(nj):
        acc = h0[i]
        for j in range(nj):
            acc += M0[i, j] * v[j]
        tau[i] = acc
        cmd[i] = saturate(acc, sat_code, tau_max)
    return tau, cmd, s, z, gain, minv, qn, dqn2, s1


class _TVSMCBase(Controller):
    """Shared RTVSMC/ATVSMC machinery: surface, arming (eq 14), the law kernel."""

    adaptive = False

    def __init__(self, model: RobotModel, config: TVSMCConfig | None = None) -> None:
        super().__init__(model)
        self.config = config if config is not None else TVSMCConfig()
        self._apply(self.config)
        self.A = np.zeros(self.n_joints)
        self.d_hat = np.array(self.config.d_hat_init)
        self._rate = np.zeros(3)
        self._t_prev: float | None = None

    def _apply(self, cfg: TVSMCConfig) -> None:
        self._K = cfg.gain_vector(self.n_joints)
        self._sw = SWITCHING_CODES[cfg.switching]
        self._sat = SATURATION_CODES[cfg.saturation]
        self._norm = INVERSE_NORMS.index(cfg.inverse_norm)

    def reconfigure(self, config: TVSMCConfig, *, rearm: bool) -> None:
        """Take new gains from the next step on; ``rearm`` re-arms the manoeuvre (new t0, A)."""
        self._apply(config)
        self.config = config
        if rearm:
            self.request_rearm()

    def _on_arm(self, e1: FloatArray, e2: FloatArray) -> None:
        c = self.config
        self.A = np.array(
            [forcing_coefficient(e1[i], e2[i], c.n, c.tf, c.delta) for i in range(self.n_joints)]
        )

    def _bounds(self) -> FloatArray:
        return np.array(self.config.d_bounds)

    def _law(
        self,
        t: float,
        t_rel: float,
        q: FloatArray,
        dq: FloatArray,
        e1: FloatArray,
        e2: FloatArray,
        ddqd: FloatArray,
    ) -> ControllerOutput:
        c = self.config
        self._adapt(t)
        M0, h0 = self.model.terms(q, dq)
        tau, cmd, s, z, gain, minv, qn, dqn2, s1 = tvsmc_kernel(
            M0, h0, q, dq, e1, e2, ddqd, self.A, self._K, self._bounds(), t_rel, c.tf, c.n,
            c.p, c.delta, c.eta, self._sw, c.epsilon, c.rho, self._sat, c.tau_max, self._norm,
        )
        if self.adaptive:
            self._rate = np.array(c.lambda_gains) * (minv * s1) * np.array([1.0, qn, dqn2])
        b = self._bounds()
        return ControllerOutput(
            tau_cmd=cmd,
            tau_unsat=tau,
            e1=e1,
            e2=e2,
            s=s,
            z=z,
            saturated=np.abs(tau) >= c.tau_max,
            t_manoeuvre=t_rel,
            scalars={"tf": c.tf, "tau_max": c.tau_max, "delta": gain, "d0": b[0], "d1": b[1],
                     "d2": b[2]},
        )

    def _adapt(self, t: float) -> None:
        """Advance d̂ over (t_prev, t] with the rate of the previous sample (ATVSMC only)."""
        if self.adaptive and self._t_prev is not None:
            dt = t - self._t_prev
            if dt > 0.0:
                step = min(dt, self.config.adapt_dt_max)
                self.d_hat = np.minimum(self.d_hat + step * self._rate, self.config.d_hat_max)
        self._t_prev = t

    def reset(self) -> None:
        super().reset()
        self.d_hat = np.array(self.config.d_hat_init)
        self._rate = np.zeros(3)
        self._t_prev = None


class RTVSMC(_TVSMCBase):
    """Robust TVSMC (Theorem 4): known uncertainty bounds d0, d1, d2."""

    mode = "rtvsmc"


class ATVSMC(_TVSMCBase):
    """Adaptive TVSMC (Theorem 5): bounds estimated online by eqs 61-63."""

    mode = "atvsmc"
    adaptive = True

    def _bounds(self) -> FloatArray:
        return self.d_hat
