"""AITSMC: adaptive integral terminal sliding-mode control of ref [50] (eqs 83-86).

s  = e2 + I,  I' = k1 sig^{β/α}(e2) + k2 sig^{β/(2α-β)}(e1),  I(t0) = 0               (83)
τ  = τ1 + τ2                                                                       (84)
τ1 = M0 q̈d + C0 q̇ + G0 - M0 (k1 sig^{β/α}(e2) + k2 sig^{β/(2α-β)}(e1))
τ2 = -M0 [ k s + (Ψᵀ Â) u(s) ],  u(s) = s/‖s‖ (printed) or s/(‖s‖ + ϵ) (boundary layer)
Â' = Γ Ψ χ(s),  χ(s) = ‖s‖ + μ if ‖s‖ > s_dz, 0 otherwise (paper: s_dz = 0)          (85-86)
Ψ  = [1, 1+‖q‖, 1+‖q̇‖, 1+‖q̇‖², 1+‖sig^{β/α}(e2)‖, 1+‖sig^{β/(2α-β)}(e·)‖, 1+‖s‖]

Choices (each a named option, reasons in docs/COMPARISON.md):

- ``exponent_pair``: the paper prints α = 7, β = 9 although it requires odd integers
  α > β > 0. ``swapped`` (default) uses α = 9, β = 7: exponents 7/9 and 7/11, both in (0, 1),
  a terminal (finite-time) integral surface. ``printed`` uses α = 7, β = 9: exponents 9/7 and
  9/5 > 1. That law is still well defined (2α - β = 5 > 0, every exponent positive, so no
  singularity) and is accepted, but it is not terminal: near zero it is weaker than linear and
  the convergence is only asymptotic. A pair with 2α - β <= 0 would make the e1 exponent
  infinite or negative (singular at e1 = 0); no choice of this option can produce one.
- ``feedback_sign``: the term M0 (k1 sig(e2) + k2 sig(e1)) of τ1 prints with "+". The
  equivalent control of eq 83 (ṡ = 0 gives ė2 = -(k1 sig(e2) + k2 sig(e1))) needs "-"
  (``minus``, default, NOTES.md): then s stays at 0 with the exact model. With ``plus`` (as
  printed) the loop does not diverge on the paper scenario (the reaching law k s holds s near
  2 I'/k), but s no longer stays on 0 and the difference feeds Â.
- ``unit_vector``: with the literal s/‖s‖ the switching term has full amplitude ΨᵀÂ for any
  s ≠ 0; a sampled loop never reaches s = 0 exactly, so χ(s) > 0 at every sample and Â grows
  without bound (test_aitsmc shows it). ``boundary_layer`` (default) uses s/(‖s‖ + ϵ).
- ``boundary_epsilon`` ϵ (not in the paper): inside the layer the switching term is a linear
  gain ΨᵀÂ/ϵ, so the sampled loop (period h) needs roughly h (k + ΨᵀÂ/ϵ) < 2; beyond that it
  chatters at full amplitude like the literal form. Since Â keeps growing (``mu``, below) a small
  ϵ only postpones that point: with ϵ = 0.05 the paper scenario crosses it after about 20 s,
  with the default ϵ = 0.2 (ΨᵀÂ up to about 380 rad/s^2 at 1 kHz) after well over 30 s.
- ``mu``: not given by the paper (it requires μ > 0). χ >= μ at every sample with s ≠ 0, so
  μ > 0 adds a constant drift Γ Ψ μ to Â that never stops. Default μ = 1e-3 rad/s keeps that
  drift small (|Ψ|·0.1/s for Γ = 100); μ = 0 is accepted to study the drift-free law.
- ``a_hat_dead_zone`` s_dz: χ(s) >= 0 and a sampled, disturbed loop never has s = 0, so Â
  never stops growing even with the boundary layer (slowly: its rate follows the residual ‖s‖
  and μ). The paper has no dead zone (s_dz = 0, default); s_dz > 0 stops the adaptation inside
  ‖s‖ <= s_dz, the classical fix, so that Â levels off.
- ``psi_error``: the 6th entry of Ψ prints as 1 + ‖e2^{β/(2α-β)}‖; ``e2`` (printed, default)
  or ``e1`` (the error that exponent multiplies in eq 83).
- η = 0.5 is listed with the AITSMC parameters but appears in none of eqs 83-86: unused.
- Norms are Euclidean; Γ is diagonal (one value or seven).

Discretisation (explicit Euler, left point, like ATVSMC's adaptation): the integrand I'(k) and
the rate Â'(k) computed at sample k are applied over the interval to sample k+1 with
dt = min(t(k+1) - t(k), adapt_dt_max); the torque at sample k uses I(k) and Â(k). Re-arming
resets I to its initial value; Â is kept (as ATVSMC keeps d̂).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from tvsmc_ros.core.config import (
    cap,
    non_negative,
    one_of,
    positive,
    vector,
)
from tvsmc_ros.core.controllers.base import Controller, ControllerOutput
from tvsmc_ros.core.controllers.common import (
    UNIT_VECTOR_CODES,
    UNIT_VECTOR_FORMS,
    FloatArray,
    MappingConfig,
    apply_saturation,
    computed_torque,
    euclidean_norm,
    param,
    per_joint,
    sig,
    unit_vector,
    validate_actuator,
)
from tvsmc_ros.core.jit import njit
from tvsmc_ros.core.models import RobotModel
from tvsmc_ros.core.saturation import SATURATION_CODES

#: (α, β) of each ``exponent_pair`` choice.
EXPONENT_PAIRS: dict[str, tuple[int, int]] = {"swapped": (9, 7), "printed": (7, 9)}
PSI_ERRORS = ("e2", "e1")
FEEDBACK_SIGNS = {"minus": -1.0, "plus": 1.0}
INTEGRAL_INITS = ("zero", "cancel")
N_PSI = 7


@dataclass(frozen=True)
class AITSMCConfig(MappingConfig):
    """Gains and options of the AITSMC of ref [50]; defaults are the paper's section 3.3 values.

    Attributes
    ----------
    exponent_pair : str
        ``swapped`` (α = 9, β = 7, default) or ``printed`` (α = 7, β = 9); see the module
        docstring for why the printed pair is accepted but not terminal.
    k1, k2 : tuple of float
        Diagonal integral-surface gains (one value or one per joint; paper: 3, 1).
    k : tuple of float
        Linear reaching gain (paper: 100) [1/s].
    gamma : tuple of float
        Diagonal adaptation gain Γ, one value or 7 (paper: 100).
    a_hat_init : tuple of float
        Initial Â, one value or 7 (paper: 0).
    a_hat_max : float
        Cap on each Âi (inf: none, as in the paper).
    mu : float
        μ of eq 86 (not given; default 1e-3) [rad/s].
    a_hat_dead_zone : float
        Adaptation dead zone s_dz of χ(s) (paper: none, 0) [rad/s].
    unit_vector : str
        ``boundary_layer`` (default) s/(‖s‖ + ϵ) or ``literal`` s/‖s‖.
    boundary_epsilon : float
        ϵ of the boundary layer [rad/s] (default 0.2; see the module docstring).
    psi_error : str
        Error in Ψ's 6th entry: ``e2`` (printed, default) or ``e1``.
    feedback_sign : str
        Sign of the feedback term of τ1: ``minus`` (default) or ``plus`` (printed).
    integral_init : str
        ``zero`` (printed ∫ from t0, default): I(t0) = 0, s(t0) = e2(t0); ``cancel``:
        I(t0) = -e2(t0), so s(t0) = 0 (no reaching phase).
    adapt_dt_max : float
        Longest interval one integration / adaptation step covers [s].
    saturation : str
        ``none`` (default, as for ANFTSMC: the paper saturates only its own law), ``smooth``,
        ``tanh`` or ``clip``.
    tau_max : float
        Torque limit τmax [N m].

    Raises
    ------
    ConfigError
        At construction, naming the field, the value and the rule it broke.
    """

    exponent_pair: str = field(
        default="swapped", metadata=param("(α, β): swapped = (9, 7) or printed = (7, 9)")
    )
    k1: tuple[float, ...] = field(
        default=(3.0,), metadata=param("integral gain k1 (one or one per joint)", "", 0.0)
    )
    k2: tuple[float, ...] = field(
        default=(1.0,), metadata=param("integral gain k2 (one or one per joint)", "", 0.0)
    )
    k: tuple[float, ...] = field(
        default=(100.0,), metadata=param("reaching gain k (one or one per joint)", "1/s", 0.0)
    )
    gamma: tuple[float, ...] = field(
        default=(100.0,), metadata=param("adaptation gain Γ (one or 7 values, eq 85)", "", 0.0)
    )
    a_hat_init: tuple[float, ...] = field(
        default=(0.0,), metadata=param("initial Â (one or 7 values)", "", 0.0)
    )
    a_hat_max: float = field(
        default=math.inf, metadata=param("cap on each Âi (inf: none, as in the paper)", "", 0.0)
    )
    mu: float = field(default=1e-3, metadata=param("μ of χ(s) (eq 86)", "rad/s", 0.0))
    a_hat_dead_zone: float = field(
        default=0.0, metadata=param("no adaptation while ‖s‖ <= this (0: paper)", "rad/s", 0.0)
    )
    unit_vector: str = field(
        default="boundary_layer",
        metadata=param("switching direction: literal s/‖s‖ or boundary_layer s/(‖s‖+ϵ)"),
    )
    boundary_epsilon: float = field(
        default=0.2, metadata=param("boundary layer ϵ of s/(‖s‖+ϵ)", "rad/s", 0.0)
    )
    psi_error: str = field(default="e2", metadata=param("error in Ψ's 6th entry: e2 or e1"))
    feedback_sign: str = field(
        default="minus", metadata=param("sign of τ1's feedback term: minus or plus (printed)")
    )
    integral_init: str = field(
        default="zero", metadata=param("integral state at t0: zero or cancel (s(t0) = 0)")
    )
    adapt_dt_max: float = field(
        default=0.05, metadata=param("longest interval one integration step covers", "s", 0.0)
    )
    saturation: str = field(
        default="none", metadata=param("actuator saturation: smooth, tanh, clip or none")
    )
    tau_max: float = field(default=50.0, metadata=param("torque limit τmax", "N m", 0.0))

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        one_of("exponent_pair", self.exponent_pair, EXPONENT_PAIRS)
        for name in ("k1", "k2", "k"):
            set_(self, name, vector(name, getattr(self, name), minimum=0.0, strict=True))
        set_(self, "gamma", vector("gamma", self.gamma, allowed_lengths=(1, N_PSI), minimum=0.0))
        set_(
            self,
            "a_hat_init",
            vector("a_hat_init", self.a_hat_init, allowed_lengths=(1, N_PSI), minimum=0.0),
        )
        set_(self, "a_hat_max", cap("a_hat_max", self.a_hat_max))
        set_(self, "mu", non_negative("mu", self.mu))
        set_(self, "a_hat_dead_zone", non_negative("a_hat_dead_zone", self.a_hat_dead_zone))
        one_of("unit_vector", self.unit_vector, UNIT_VECTOR_FORMS)
        set_(self, "boundary_epsilon", positive("boundary_epsilon", self.boundary_epsilon))
        one_of("psi_error", self.psi_error, PSI_ERRORS)
        one_of("feedback_sign", self.feedback_sign, FEEDBACK_SIGNS)
        one_of("integral_init", self.integral_init, INTEGRAL_INITS)
        set_(self, "adapt_dt_max", positive("adapt_dt_max", self.adapt_dt_max))
        validate_actuator(self)

    @property
    def alpha(self) -> int:
        """α of the chosen pair."""
        return EXPONENT_PAIRS[self.exponent_pair][0]

    @property
    def beta(self) -> int:
        """β of the chosen pair."""
        return EXPONENT_PAIRS[self.exponent_pair][1]

    @property
    def exponents(self) -> tuple[float, float]:
        """(β/α, β/(2α-β)): the e2 and e1 exponents of eq 83."""
        a, b = self.alpha, self.beta
        return b / a, b / (2 * a - b)


@njit
def aitsmc_kernel(
    M0: FloatArray,
    h0: FloatArray,
    q: FloatArray,
    dq: FloatArray,
    e1: FloatArray,
    e2: FloatArray,
    ddqd: FloatArray,
    integral: FloatArray,
    k1: FloatArray,
    k2: FloatArray,
    k: FloatArray,
    a_hat: FloatArray,
    r2: float,
    r1: float,
    psi_e1: bool,
    uv_code: int,
    eps: float,
    mu: float,
    dead_zone: float,
    fb_sign: float,
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, float, float]:
    """The AITSMC law for any joint count (r2 = β/α, r1 = β/(2α-β), fb_sign = -1 or +1).

    Returns
    -------
    tau : (n,) law output before saturation [N m]
    s : (n,) sliding variable of eq 83 [rad/s]
    f : (n,) integrand I' of eq 83 [rad/s^2]
    psi : (7,) regressor Ψ of eq 85
    gain : Ψᵀ Â [rad/s^2]
    chi : χ(s) of eq 86 [rad/s]
    """
    nj = e1.shape[0]
    s = np.empty(nj)
    f = np.empty(nj)
    g2 = np.empty(nj)
    g1 = np.empty(nj)
    for i in range(nj):
        g2[i] = sig(e2[i], r2)
        g1[i] = sig(e1[i], r1)
        f[i] = k1[i] * g2[i] + k2[i] * g1[i]  # eq 83 integrand
        s[i] = e2[i] + integral[i]  # eq 83
    s_norm = euclidean_norm(s)
    dq_norm = euclidean_norm(dq)
    psi = np.empty(7)  # eq 85
    psi[0] = 1.0
    psi[1] = 1.0 + euclidean_norm(q)
    psi[2] = 1.0 + dq_norm
    psi[3] = 1.0 + dq_norm * dq_norm
    psi[4] = 1.0 + euclidean_norm(g2)
    if psi_e1:
        psi[5] = 1.0 + euclidean_norm(g1)
    else:
        e2r1 = np.empty(nj)
        for i in range(nj):
            e2r1[i] = sig(e2[i], r1)
        psi[5] = 1.0 + euclidean_norm(e2r1)
    psi[6] = 1.0 + s_norm
    gain = 0.0
    for j in range(7):
        gain += psi[j] * a_hat[j]
    u = unit_vector(s, uv_code, eps)
    v = np.empty(nj)
    for i in range(nj):
        v[i] = ddqd[i] + fb_sign * f[i] - k[i] * s[i] - gain * u[i]  # eq 84: τ1, τ2
    tau = computed_torque(M0, h0, v)
    chi = s_norm + mu if s_norm > dead_zone else 0.0  # eq 86 (dead_zone = 0: as printed)
    return tau, s, f, psi, gain, chi


class AITSMC(Controller):
    """Adaptive integral terminal SMC of ref [50] (paper eqs 83-86)."""

    mode = "aitsmc"

    def __init__(self, model: RobotModel, config: AITSMCConfig | None = None) -> None:
        super().__init__(model)
        self.config = config if config is not None else AITSMCConfig()
        self._apply(self.config)
        self.a_hat = self._init_a_hat(self.config)
        self.integral = np.zeros(self.n_joints)
        self._rate = np.zeros(N_PSI)
        self._f = np.zeros(self.n_joints)
        self._t_prev: float | None = None

    @staticmethod
    def _init_a_hat(cfg: AITSMCConfig) -> FloatArray:
        return per_joint("a_hat_init", cfg.a_hat_init, N_PSI)

    def _apply(self, cfg: AITSMCConfig) -> None:
        n = self.n_joints
        self._k1 = per_joint("k1", cfg.k1, n)
        self._k2 = per_joint("k2", cfg.k2, n)
        self._k = per_joint("k", cfg.k, n)
        self._gamma = per_joint("gamma", cfg.gamma, N_PSI)
        self._r2, self._r1 = cfg.exponents
        self._uv = UNIT_VECTOR_CODES[cfg.unit_vector]
        self._sat = SATURATION_CODES[cfg.saturation]

    def reconfigure(self, config: AITSMCConfig, *, rearm: bool) -> None:
        """Take new gains from the next step on; ``rearm`` re-arms the manoeuvre (new t0, I)."""
        self._apply(config)
        self.config = config
        if rearm:
            self.request_rearm()

    def _on_arm(self, e1: FloatArray, e2: FloatArray) -> None:
        self.integral = -e2.copy() if self.config.integral_init == "cancel" else np.zeros_like(e2)
        self._f = np.zeros(self.n_joints)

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
        self._advance(t)
        M0, h0 = self.model.terms(q, dq)
        tau, s, f, psi, gain, chi = aitsmc_kernel(
            M0,
            h0,
            q,
            dq,
            e1,
            e2,
            ddqd,
            self.integral,
            self._k1,
            self._k2,
            self._k,
            self.a_hat,
            self._r2,
            self._r1,
            c.psi_error == "e1",
            self._uv,
            c.boundary_epsilon,
            c.mu,
            c.a_hat_dead_zone,
            FEEDBACK_SIGNS[c.feedback_sign],
        )
        self._f = f
        self._rate = self._gamma * psi * chi
        cmd = apply_saturation(tau, self._sat, c.tau_max)
        scalars = {"tau_max": c.tau_max, "delta": gain}
        for j in range(N_PSI):
            scalars[f"a_hat{j}"] = float(self.a_hat[j])
        return ControllerOutput(
            tau_cmd=cmd,
            tau_unsat=tau,
            e1=e1,
            e2=e2,
            s=s,
            z=np.zeros(self.n_joints),
            saturated=np.abs(tau) >= c.tau_max,
            t_manoeuvre=t_rel,
            scalars=scalars,
        )

    def _advance(self, t: float) -> None:
        """Advance I and Â over (t_prev, t] with the rates of the previous sample.

        Arming zeroes the stored integrand, so the integral is not advanced at the arming sample.
        """
        if self._t_prev is not None:
            dt = t - self._t_prev
            if dt > 0.0:
                step = min(dt, self.config.adapt_dt_max)
                self.integral = self.integral + step * self._f
                self.a_hat = np.minimum(self.a_hat + step * self._rate, self.config.a_hat_max)
        self._t_prev = t

    def reset(self) -> None:
        """Forget the manoeuvre, the integral and the adaptive estimates."""
        super().reset()
        self.a_hat = self._init_a_hat(self.config)
        self.integral = np.zeros(self.n_joints)
        self._rate = np.zeros(N_PSI)
        self._f = np.zeros(self.n_joints)
        self._t_prev = None
