"""ANFTSMC: adaptive nonsingular fast terminal sliding-mode control of ref [24] (eqs 78-82).

s  = e1 + k1 sig^α(e1) + k2 sig^β(e2)                                             (78)
τ  = τ1 + τ2                                                                       (79)
τ1 = M0 q̈d + C0 q̇ + G0 - M0 (1/(β k2)) |e2|^{2-β} (1 + α k1 |e1|^{α-1}) sign(e2)
τ2 = -M0 [ k s + (b̂0 + b̂1 ‖q‖ + b̂2 ‖q̇‖² + η) sw(s) ]
b̂i' = λi Σ_j |s_j| |e2_j|^{β-1} φi,  φ = [1, ‖q‖, ‖q̇‖²]                              (80-82)

Reading of the garbled print (each a choice, see docs/COMPARISON.md):

- The τ1 fraction prints as "M0 |e2|^{2-β}(1 + α k1 |e1|^{α-1}) sign(e2) - β k2": it is the
  equivalent control of the NFTSM surface (78), ė2 = -(1/(β k2)) |e2|^{2-β} (1 + α k1
  |e1|^{α-1}) sign(e2), i.e. ṡ = 0 solved for ė2, so it enters with a minus sign (NOTES.md).
- The reaching law of τ2 is printed with sign(s) (``switching="sign"``, the default); the
  paper's own fsat (eq 73) is available as ``switching="fsat"``.
- "|s| . |e2|^{β-1}" in eqs 80-82 is read as the inner product Σ_j |s_j| |e2_j|^{β-1}: with
  ṡ = β k2 diag(|e2|^{β-1}) (ė2 - ė2,eq) this is the term the Lyapunov derivative of
  ½ sᵀs + Σ b̃i²/(2λi) needs (β k2 absorbed in λi); |q|, |q̇|² are read as Euclidean norms.
- Exponents: 2 - β > 0 and β - 1 > 0 for 1 < β < 2, α - 1 > 0 for α > β, so every power has a
  positive exponent and is continuous and finite at 0: the law is nonsingular, no guard needed.
  The config enforces 1 < β < 2 and α > β (ref [24]).

Discretisation of eqs 80-82 (as ATVSMC's): explicit Euler, left point, b̂(k+1) = b̂(k) +
min(t(k+1) - t(k), adapt_dt_max) rate(k); the torque at sample k uses b̂(k). Rates are >= 0.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from tvsmc_ros.core.config import (
    ConfigError,
    cap,
    finite,
    in_open_interval,
    non_negative,
    positive,
    vector,
)
from tvsmc_ros.core.controllers.base import Controller, ControllerOutput
from tvsmc_ros.core.controllers.common import (
    FloatArray,
    MappingConfig,
    apply_saturation,
    computed_torque,
    param,
    per_joint,
    sig,
    validate_actuator,
    validate_switching,
)
from tvsmc_ros.core.jit import njit
from tvsmc_ros.core.models import RobotModel
from tvsmc_ros.core.saturation import SATURATION_CODES
from tvsmc_ros.core.switching import SWITCHING_CODES, switch


@dataclass(frozen=True)
class ANFTSMCConfig(MappingConfig):
    """Gains and options of the ANFTSMC of ref [24]; defaults are the paper's section 3.3 values.

    Attributes
    ----------
    alpha, beta : float
        Surface exponents α, β of eq 78 (paper: 2, 5/3); 1 < β < 2 and α > β are enforced.
    k1, k2 : tuple of float
        Diagonal surface gains (one value or one per joint; paper: 1, 1); the surface s of eq 78
        is in rad when k2 is read in rad^(1-β) s^β.
    k : tuple of float
        Linear reaching gain k of eq 79 (paper: 250) [1/s].
    eta : float
        Switching margin η (paper: 0.5) [rad/s^2].
    lambda_gains, b_hat_init : tuple of float
        Adaptation gains λ0..λ2 and initial estimates b̂0..b̂2 (paper: 0.01, 0).
    b_hat_max : float
        Cap on each b̂i (inf: none, as in the paper).
    adapt_dt_max : float
        Longest interval one adaptation step integrates [s].
    switching : str
        ``sign`` (printed, default) or ``fsat`` (eq 73 with ``epsilon``, ``rho``).
    saturation : str
        ``none`` (default: the paper saturates only its own controller, and its Fig. 19 / ISV
        discussion says the comparison torques exceed 50 N m), ``smooth``, ``tanh`` or ``clip``.
    tau_max : float
        Torque limit τmax of the saturation and of the ``saturated`` flag [N m].

    Raises
    ------
    ConfigError
        At construction, naming the field, the value and the rule it broke.
    """

    alpha: float = field(default=2.0, metadata=param("surface exponent α (> β)", "", 1.0))
    beta: float = field(
        default=5.0 / 3.0, metadata=param("surface exponent β, 1 < β < 2", "", 1.0, 2.0)
    )
    k1: tuple[float, ...] = field(
        default=(1.0,), metadata=param("surface gain k1 (one or one per joint)", "", 0.0)
    )
    k2: tuple[float, ...] = field(
        default=(1.0,), metadata=param("surface gain k2 (one or one per joint)", "", 0.0)
    )
    k: tuple[float, ...] = field(
        default=(250.0,), metadata=param("reaching gain k (one or one per joint)", "1/s", 0.0)
    )
    eta: float = field(default=0.5, metadata=param("switching margin η", "rad/s^2", 0.0))
    lambda_gains: tuple[float, ...] = field(
        default=(0.01, 0.01, 0.01), metadata=param("adaptation gains λ0..λ2 (eqs 80-82)", "", 0.0)
    )
    b_hat_init: tuple[float, ...] = field(
        default=(0.0, 0.0, 0.0), metadata=param("initial estimates b̂0..b̂2", "", 0.0)
    )
    b_hat_max: float = field(
        default=math.inf, metadata=param("cap on each b̂i (inf: none, as in the paper)", "", 0.0)
    )
    adapt_dt_max: float = field(
        default=0.05, metadata=param("longest interval one adaptation step integrates", "s", 0.0)
    )
    switching: str = field(default="sign", metadata=param("switching function: sign or fsat"))
    epsilon: float = field(default=0.1, metadata=param("fsat boundary ε (eq 73)", "", 0.0))
    rho: float = field(default=0.7, metadata=param("fsat exponent ρ in (0, 1)", "", 0.0, 1.0))
    saturation: str = field(
        default="none", metadata=param("actuator saturation: smooth, tanh, clip or none")
    )
    tau_max: float = field(default=50.0, metadata=param("torque limit τmax", "N m", 0.0))

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        beta = in_open_interval("beta", self.beta, 1.0, 2.0)
        set_(self, "beta", beta)
        alpha = finite("alpha", self.alpha)
        if alpha <= beta:
            raise ConfigError("alpha", self.alpha, f"must be > beta = {beta:g} (ref [24])")
        set_(self, "alpha", alpha)
        for name in ("k1", "k2", "k"):
            set_(self, name, vector(name, getattr(self, name), minimum=0.0, strict=True))
        set_(self, "eta", non_negative("eta", self.eta))
        set_(self, "lambda_gains", vector("lambda_gains", self.lambda_gains, length=3, minimum=0.0))
        set_(self, "b_hat_init", vector("b_hat_init", self.b_hat_init, length=3, minimum=0.0))
        set_(self, "b_hat_max", cap("b_hat_max", self.b_hat_max))
        set_(self, "adapt_dt_max", positive("adapt_dt_max", self.adapt_dt_max))
        validate_switching(self)
        validate_actuator(self)


@njit
def anftsmc_kernel(
    M0: FloatArray,
    h0: FloatArray,
    q: FloatArray,
    dq: FloatArray,
    e1: FloatArray,
    e2: FloatArray,
    ddqd: FloatArray,
    k1: FloatArray,
    k2: FloatArray,
    k: FloatArray,
    alpha: float,
    beta: float,
    b_hat: FloatArray,
    eta: float,
    sw_code: int,
    eps: float,
    rho: float,
) -> tuple[FloatArray, FloatArray, float, float, float, float]:
    """The ANFTSMC law for any joint count.

    Returns
    -------
    tau : (n,) law output before saturation [N m]
    s : (n,) sliding variable of eq 78 [rad]
    gain : b̂0 + b̂1 ‖q‖ + b̂2 ‖q̇‖² [rad/s^2]
    qn, dqn2 : ‖q‖ [rad], ‖q̇‖² [rad^2/s^2]
    weight : Σ_j |s_j| |e2_j|^{β-1}, the common factor of eqs 80-82
    """
    nj = e1.shape[0]
    qn = 0.0
    dqn2 = 0.0
    for i in range(nj):
        qn += q[i] * q[i]
        dqn2 += dq[i] * dq[i]
    qn = math.sqrt(qn)
    gain = b_hat[0] + b_hat[1] * qn + b_hat[2] * dqn2
    s = np.empty(nj)
    v = np.empty(nj)
    weight = 0.0
    for i in range(nj):
        a1 = abs(e1[i])
        a2 = abs(e2[i])
        s[i] = e1[i] + k1[i] * sig(e1[i], alpha) + k2[i] * sig(e2[i], beta)  # eq 78
        # eq 79, τ1: equivalent control; exponents 2-β > 0, α-1 > 0 (nonsingular)
        eq = (
            sig(e2[i], 2.0 - beta)
            * (1.0 + alpha * k1[i] * math.pow(a1, alpha - 1.0))
            / (beta * k2[i])
        )
        # eq 79, τ2: reaching law
        v[i] = ddqd[i] - eq - k[i] * s[i] - (gain + eta) * switch(s[i], sw_code, eps, rho)
        weight += abs(s[i]) * math.pow(a2, beta - 1.0)  # eqs 80-82
    tau = computed_torque(M0, h0, v)
    return tau, s, gain, qn, dqn2, weight


class ANFTSMC(Controller):
    """Adaptive nonsingular fast terminal SMC of ref [24] (paper eqs 78-82)."""

    mode = "anftsmc"

    def __init__(self, model: RobotModel, config: ANFTSMCConfig | None = None) -> None:
        super().__init__(model)
        self.config = config if config is not None else ANFTSMCConfig()
        self._apply(self.config)
        self.b_hat = np.array(self.config.b_hat_init)
        self._rate = np.zeros(3)
        self._t_prev: float | None = None

    def _apply(self, cfg: ANFTSMCConfig) -> None:
        n = self.n_joints
        self._k1 = per_joint("k1", cfg.k1, n)
        self._k2 = per_joint("k2", cfg.k2, n)
        self._k = per_joint("k", cfg.k, n)
        self._sw = SWITCHING_CODES[cfg.switching]
        self._sat = SATURATION_CODES[cfg.saturation]

    def reconfigure(self, config: ANFTSMCConfig, *, rearm: bool) -> None:
        """Take new gains from the next step on; ``rearm`` re-arms the manoeuvre (new t0)."""
        self._apply(config)
        self.config = config
        if rearm:
            self.request_rearm()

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
        tau, s, gain, qn, dqn2, weight = anftsmc_kernel(
            M0,
            h0,
            q,
            dq,
            e1,
            e2,
            ddqd,
            self._k1,
            self._k2,
            self._k,
            c.alpha,
            c.beta,
            self.b_hat,
            c.eta,
            self._sw,
            c.epsilon,
            c.rho,
        )
        self._rate = np.array(c.lambda_gains) * weight * np.array([1.0, qn, dqn2])
        cmd = apply_saturation(tau, self._sat, c.tau_max)
        b = self.b_hat
        return ControllerOutput(
            tau_cmd=cmd,
            tau_unsat=tau,
            e1=e1,
            e2=e2,
            s=s,
            z=np.zeros(self.n_joints),
            saturated=np.abs(tau) >= c.tau_max,
            t_manoeuvre=t_rel,
            scalars={
                "tau_max": c.tau_max,
                "delta": gain,
                "b_hat0": float(b[0]),
                "b_hat1": float(b[1]),
                "b_hat2": float(b[2]),
            },
        )

    def _adapt(self, t: float) -> None:
        """Advance b̂ over (t_prev, t] with the rate of the previous sample (eqs 80-82)."""
        if self._t_prev is not None:
            dt = t - self._t_prev
            if dt > 0.0:
                step = min(dt, self.config.adapt_dt_max)
                self.b_hat = np.minimum(self.b_hat + step * self._rate, self.config.b_hat_max)
        self._t_prev = t

    def reset(self) -> None:
        """Forget the manoeuvre and the adaptive estimates (back to ``b_hat_init``)."""
        super().reset()
        self.b_hat = np.array(self.config.b_hat_init)
        self._rate = np.zeros(3)
        self._t_prev = None
