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
    cap,
    finite,
    in_half_open,
    one_of,
    positive,
    vector,
)
from tvsmc_ros.core.controllers.base import Controller, ControllerOutput, _vec
from tvsmc_ros.core.controllers.common import validate_actuator, validate_switching
from tvsmc_ros.core.jit import njit
from tvsmc_ros.core.models import RobotModel, TwoLinkArm, two_link_terms
from tvsmc_ros.core.saturation import SATURATION_CODES, saturate
from tvsmc_ros.core.sliding_surface import (
    forcing_coefficient,
    forcing_profile,
    regularised_horizon,
)
from tvsmc_ros.core.switching import SWITCHING_CODES, switch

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
        metadata=_p(
            "RTVSMC uncertainty bounds d0, d1, d2 (eq 47)", "N m, N m/rad, N m s^2/rad^2", 0.0
        ),
    )
    lambda_gains: tuple[float, ...] = field(
        default=(0.01, 0.01, 0.01),
        metadata=_p("ATVSMC adaptation gains λ0..λ2 (eqs 61-63)", "", 0.0),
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
        set_(self, "d_hat_max", cap("d_hat_max", self.d_hat_max))
        for i, v in enumerate(self.d_hat_init):
            if v > self.d_hat_max:
                raise ConfigError(
                    f"d_hat_init[{i}]", v, f"must be <= d_hat_max = {self.d_hat_max:g}"
                )
        set_(self, "adapt_dt_max", positive("adapt_dt_max", self.adapt_dt_max))
        validate_switching(self)
        validate_actuator(self)
        one_of("inverse_norm", self.inverse_norm, INVERSE_NORMS)

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any]) -> TVSMCConfig:
        """Build from a mapping of field names; unknown names are refused."""
        known = {f.name for f in fields(cls)}
        for key in values:
            if key not in known:
                names = ", ".join(sorted(known))
                raise ConfigError(key, values[key], f"unknown option (known: {names})")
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
            return 1.0 / lam_min  # type: ignore[no-any-return]  # (numpy scalars)
        return math.sqrt(a * a + 2.0 * b * b + c * c) / det  # type: ignore[no-any-return]
    if code == 0:
        return 1.0 / np.linalg.eigvalsh(M)[0]  # type: ignore[no-any-return]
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
            ddqd[i]
            - n * e2[i] / T
            - chi * n * e1[i] / (T * T)
            + A[i] * dphi
            - K[i] * s[i]
            - (gain + eta) * switch(s[i], sw_code, eps, rho)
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


@njit
def adapt_estimates(
    d_hat: FloatArray, rate: FloatArray, step: float, d_hat_max: float
) -> FloatArray:
    """d̂ + step·rate, capped at ``d_hat_max`` (explicit Euler step of eqs 61-63)."""
    out = np.empty(3)
    for i in range(3):
        out[i] = min(d_hat[i] + step * rate[i], d_hat_max)
    return out


@njit
def adaptation_rate(lam: FloatArray, minv: float, s1: float, qn: float, dqn2: float) -> FloatArray:
    """d̂i' = λi ‖M0⁻¹‖ |s|₁ φi, φ = [1, ‖q‖, ‖q̇‖²] (eqs 61-63) [units of d̂i per s]."""
    g = minv * s1
    out = np.empty(3)
    out[0] = lam[0] * g * 1.0
    out[1] = lam[1] * g * qn
    out[2] = lam[2] * g * dqn2
    return out


@njit
def tvsmc_two_link_law(
    prm: FloatArray,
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
    """:func:`tvsmc_kernel` with M0, C0 q̇ + G0 of the nominal 2-link arm computed inline.

    Same operations as ``TwoLinkArm.terms`` followed by :func:`tvsmc_kernel` (so bit-identical
    results), without the Python round trip; ``prm`` is ``TwoLinkParams.as_array()``.
    """
    m11, m12, m22, b1, b2 = two_link_terms(prm, q[0], q[1], dq[0], dq[1])
    M0 = np.empty((2, 2))
    M0[0, 0] = m11
    M0[0, 1] = m12
    M0[1, 0] = m12
    M0[1, 1] = m22
    h0 = np.empty(2)
    h0[0] = b1
    h0[1] = b2
    return tvsmc_kernel(
        M0,
        h0,
        q,
        dq,
        e1,
        e2,
        ddqd,
        A,
        K,
        bounds,
        t_rel,
        tf,
        n,
        p,
        delta,
        eta,
        sw_code,
        eps,
        rho,
        sat_code,
        tau_max,
        norm_code,
    )


#: Layout of the packed configuration vector of :func:`tvsmc_two_link_step`.
CFG_LAYOUT = (
    "tf",
    "n",
    "p",
    "delta",
    "eta",
    "epsilon",
    "rho",
    "tau_max",
    "d_hat_max",
    "switching",
    "saturation",
    "inverse_norm",
    "adaptive",
)

#: Status codes of :func:`tvsmc_two_link_step`.
STEP_OK, STEP_BAD_INPUT, STEP_BAD_TORQUE = 0, 1, 2


@njit
def tvsmc_two_link_step(
    prm: FloatArray,
    q: FloatArray,
    dq: FloatArray,
    qd: FloatArray,
    dqd: FloatArray,
    ddqd: FloatArray,
    A: FloatArray,
    K: FloatArray,
    bounds: FloatArray,
    rate: FloatArray,
    lam: FloatArray,
    cfg: FloatArray,
    t_rel: float,
    adapt_step: float,
) -> tuple[int, FloatArray, NDArray[np.bool_], FloatArray]:
    """One armed TVSMC step of the 2-link arm in a single compiled call (the hot path).

    Does what ``Controller.step`` + ``_TVSMCBase._law`` do on an armed controller, in the same
    floating-point order: input check, e1 = q - q_d, e2 = q̇ - q̇_d, the adaptive update
    d̂ <- min(d̂ + ``adapt_step`` · rate, d̂max) when ``adapt_step > 0`` (ATVSMC), the law
    (:func:`tvsmc_two_link_law`), the saturation flags and the next adaptation rate.

    Parameters
    ----------
    prm : packed nominal model (``TwoLinkParams.as_array``)
    q, dq, qd, dqd, ddqd : (2,) state [rad, rad/s] and reference [rad, rad/s, rad/s^2]
    A : (2,) forcing coefficients of eq 14 [rad/s]
    K : (2,) diagonal gain [1/s]
    bounds : (3,) d (RTVSMC) or the current d̂ (ATVSMC)
    rate : (3,) adaptation rate computed at the previous sample [per s]
    lam : (3,) adaptation gains λ
    cfg : packed scalars in the order of :data:`CFG_LAYOUT` (codes as floats)
    t_rel : time since t0 [s]
    adapt_step : adaptation interval [s] (0: no update at this sample)

    Returns
    -------
    status : int
        :data:`STEP_OK`, :data:`STEP_BAD_INPUT` (nothing computed) or :data:`STEP_BAD_TORQUE`.
    res : (6, 2) rows τ_unsat, τ_cmd [N m], e1 [rad], e2, s, z [rad/s]
    sat : (2,) bool, |τ_unsat| >= τmax
    aux : (7,) [Δ, d̂0, d̂1, d̂2 (the bounds used), rate0, rate1, rate2 (for the next sample)]
    """
    res = np.empty((6, 2))
    sat = np.zeros(2, dtype=np.bool_)
    aux = np.empty(7)
    for i in range(2):
        if not (
            math.isfinite(q[i])
            and math.isfinite(dq[i])
            and math.isfinite(qd[i])
            and math.isfinite(dqd[i])
            and math.isfinite(ddqd[i])
        ):
            return STEP_BAD_INPUT, res, sat, aux
    e1 = np.empty(2)
    e2 = np.empty(2)
    for i in range(2):
        e1[i] = q[i] - qd[i]
        e2[i] = dq[i] - dqd[i]
    adaptive = cfg[12] > 0.5
    if adaptive and adapt_step > 0.0:
        b = adapt_estimates(bounds, rate, adapt_step, cfg[8])
    else:
        b = bounds
    tau, cmd, s, z, gain, minv, qn, dqn2, s1 = tvsmc_two_link_law(
        prm,
        q,
        dq,
        e1,
        e2,
        ddqd,
        A,
        K,
        b,
        t_rel,
        cfg[0],
        cfg[1],
        cfg[2],
        cfg[3],
        cfg[4],
        int(cfg[9]),
        cfg[5],
        cfg[6],
        int(cfg[10]),
        cfg[7],
        int(cfg[11]),
    )
    r = adaptation_rate(lam, minv, s1, qn, dqn2) if adaptive else rate
    aux[0] = gain
    for i in range(3):
        aux[1 + i] = b[i]
        aux[4 + i] = r[i]
    status = STEP_OK
    for i in range(2):
        res[0, i] = tau[i]
        res[1, i] = cmd[i]
        res[2, i] = e1[i]
        res[3, i] = e2[i]
        res[4, i] = s[i]
        res[5, i] = z[i]
        sat[i] = abs(tau[i]) >= cfg[7]
        if not math.isfinite(cmd[i]):
            status = STEP_BAD_TORQUE
    return status, res, sat, aux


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
        self._lam = np.array(cfg.lambda_gains)
        self._dbounds = np.array(cfg.d_bounds)
        self._prm = self.model.packed if type(self.model) is TwoLinkArm else None
        self._bounds_scalars = {"d0": cfg.d_bounds[0], "d1": cfg.d_bounds[1], "d2": cfg.d_bounds[2]}
        self._cfgvec = np.array(
            [
                cfg.tf,
                cfg.n,
                cfg.p,
                cfg.delta,
                cfg.eta,
                cfg.epsilon,
                cfg.rho,
                cfg.tau_max,
                cfg.d_hat_max,
                float(self._sw),
                float(self._sat),
                float(self._norm),
                1.0 if self.adaptive else 0.0,
            ]
        )

    def step(
        self,
        t: float,
        q: FloatArray,
        dq: FloatArray,
        qd: FloatArray,
        dqd: FloatArray,
        ddqd: FloatArray,
    ) -> ControllerOutput:
        """One control step (see :meth:`Controller.step`).

        With the nominal 2-link model and an armed manoeuvre this runs one compiled call
        (:func:`tvsmc_two_link_step`); arming steps and other models take the generic path.
        Both give bit-identical numbers (``test_tvsmc.py`` checks it).
        """
        if (
            self._prm is None
            or self.t0 is None
            or self._rearm_pending
            or type(t) is not float
            or not math.isfinite(t)
        ):
            return super().step(t, q, dq, qd, dqd, ddqd)
        q, dq, qd, dqd, ddqd = _vec(q), _vec(dq), _vec(qd), _vec(dqd), _vec(ddqd)
        if not (q.shape == dq.shape == qd.shape == dqd.shape == ddqd.shape == (2,)):
            return super().step(t, q, dq, qd, dqd, ddqd)  # raises the shape error
        adapt_step = 0.0
        if self.adaptive and self._t_prev is not None:
            dt = t - self._t_prev
            if dt > 0.0:
                adapt_step = min(dt, self.config.adapt_dt_max)
        t_rel = t - self.t0
        status, res, sat, aux = tvsmc_two_link_step(
            self._prm,
            q,
            dq,
            qd,
            dqd,
            ddqd,
            self.A,
            self._K,
            self._bounds(),
            self._rate,
            self._lam,
            self._cfgvec,
            t_rel,
            adapt_step,
        )
        if status == STEP_BAD_INPUT:
            raise ValueError("non-finite controller input (NaN or inf)")
        c = self.config
        if self.adaptive:
            self.d_hat = aux[1:4]
            self._rate = aux[4:7]
            scal = {
                "tf": c.tf,
                "tau_max": c.tau_max,
                "delta": float(aux[0]),
                "d0": float(aux[1]),
                "d1": float(aux[2]),
                "d2": float(aux[3]),
            }
        else:
            scal = {
                "tf": c.tf,
                "tau_max": c.tau_max,
                "delta": float(aux[0]),
                **self._bounds_scalars,
            }
        self._t_prev = t
        if status == STEP_BAD_TORQUE:
            raise FloatingPointError(f"{self.mode}: non-finite torque computed")
        return ControllerOutput.fast(
            res[1], res[0], res[2], res[3], res[4], res[5], sat, t_rel, scal
        )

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
        """The bounds the law uses: d of eq 55 (RTVSMC) or the estimates d̂ (ATVSMC)."""
        return self._dbounds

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
        b = self._bounds()
        # Everything after the model terms (M0, C0 q̇ + G0), shared by both kernels.
        rest = (
            q, dq, e1, e2, ddqd, self.A, self._K, b, t_rel,
            c.tf, c.n, c.p, c.delta, c.eta, self._sw, c.epsilon, c.rho, self._sat, c.tau_max,
            self._norm,
        )  # fmt: skip
        if self._prm is not None:  # the nominal 2-link arm: terms computed inside the kernel
            out = tvsmc_two_link_law(self._prm, *rest)
        else:
            M0, h0 = self.model.terms(q, dq)
            out = tvsmc_kernel(M0, h0, *rest)
        tau, cmd, s, z, gain, minv, qn, dqn2, s1 = out
        if self.adaptive:
            self._rate = adaptation_rate(self._lam, minv, s1, qn, dqn2)
            scal = {
                "tf": c.tf,
                "tau_max": c.tau_max,
                "delta": gain,
                "d0": float(b[0]),
                "d1": float(b[1]),
                "d2": float(b[2]),
            }
        else:
            scal = {"tf": c.tf, "tau_max": c.tau_max, "delta": gain, **self._bounds_scalars}
        return ControllerOutput(
            tau_cmd=cmd,
            tau_unsat=tau,
            e1=e1,
            e2=e2,
            s=s,
            z=z,
            saturated=np.abs(tau) >= c.tau_max,
            t_manoeuvre=t_rel,
            scalars=scal,
        )

    def _adapt(self, t: float) -> None:
        """Advance d̂ over (t_prev, t] with the rate of the previous sample (ATVSMC only)."""
        if self.adaptive and self._t_prev is not None:
            dt = t - self._t_prev
            if dt > 0.0:
                step = min(dt, self.config.adapt_dt_max)
                self.d_hat = adapt_estimates(self.d_hat, self._rate, step, self.config.d_hat_max)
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
