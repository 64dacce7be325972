"""The tracking laws vectorised across R runs of the 2-link arm (batched controllers).

One object steps all runs of a batch at once: per-run state (forcing coefficients A, adaptive
estimates, integrals) lives in (R,) or (k, R) arrays, the reference is common to all runs, and the
nominal model M0, C0, G0 is the same for every run but evaluated at each run's own q, q̇.
Each law performs the operations of its scalar counterpart in ``core/controllers`` (RTVSMC and
ATVSMC of ``tvsmc.py``, ``ctpd.py``, ``anftsmc.py``, ``aitsmc.py``), in the same order and with
the same discretisation of the adaptive and integral states (explicit Euler, left point,
interval capped at ``adapt_dt_max``), so run r of a batch is the run a scalar controller would
produce; ``test_batch.py`` checks every mode against ``simulate``.

The elementwise helpers (:func:`batch_switch`, :func:`batch_saturate`, :func:`batch_sig`) are the
array forms of ``switching.switch``, ``saturation.saturate`` and ``controllers.common.sig``.

The laws are plain numpy with or without numba: one law evaluation per control step costs
about as much as one of the 40 plant evaluations of a step's RK4 substeps, numba's fused array
expressions were measured no faster than numpy at R = 1000, and plain numpy has no compile time
(tens of seconds cold, in every fresh Dask worker). numpy's transcendental functions may differ
from libm's in the last bit, so a batched run can differ from ``simulate`` by rounding (1e-12
rad order over a short run; the tests require <= 1e-9 rad).
Codes are those of :data:`~tvsmc_ros.core.switching.SWITCHING_CODES`,
:data:`~tvsmc_ros.core.saturation.SATURATION_CODES` and
:data:`~tvsmc_ros.core.controllers.common.UNIT_VECTOR_CODES`.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Mapping
from dataclasses import fields
from typing import Any

import numpy as np
from numpy.typing import NDArray

from tvsmc_ros.core.batch_plant import arm_constants, batch_terms
from tvsmc_ros.core.config import ConfigError
from tvsmc_ros.core.controllers import CONTROLLERS
from tvsmc_ros.core.controllers.aitsmc import FEEDBACK_SIGNS, N_PSI, AITSMCConfig
from tvsmc_ros.core.controllers.anftsmc import ANFTSMCConfig
from tvsmc_ros.core.controllers.common import UNIT_VECTOR_CODES, per_joint
from tvsmc_ros.core.controllers.ctpd import CTPDConfig
from tvsmc_ros.core.controllers.tvsmc import INVERSE_NORMS, TVSMCConfig
from tvsmc_ros.core.models import TwoLinkParams
from tvsmc_ros.core.saturation import SATURATION_CODES
from tvsmc_ros.core.sliding_surface import forcing_profile, regularised_horizon
from tvsmc_ros.core.switching import SWITCHING_CODES

FloatArray = NDArray[np.float64]

#: Reference at one sample, common to all runs: (q_d1, q_d2, q̇_d1, q̇_d2, q̈_d1, q̈_d2).
RefSample = tuple[float, float, float, float, float, float]


# ----------------------------------------------------------------------- elementwise helpers
def batch_switch(s: FloatArray, code: int, eps: float, rho: float) -> FloatArray:
    """sw(s) per entry: sign (code 0) or fsat of eq 73 (code 1, boundary ε, exponent ρ)."""
    sg = np.sign(s)
    if code == 0:
        return sg
    a = np.abs(s)
    return np.where(a > eps, sg, sg * (a / eps) ** rho)


def batch_saturate(tau: FloatArray, code: int, tau_max: float) -> FloatArray:
    """Γ(τ) per entry [N m]: 0 smooth, 1 tanh, 2 clip, 3 none (as ``saturation.saturate``)."""
    if code == 0:
        a = np.abs(tau)
        return np.where(a > 1e300, np.sign(tau) * tau_max, tau_max * tau / (a + tau_max))
    if code == 1:
        return tau_max * np.tanh(tau / tau_max)
    if code == 2:
        return np.minimum(np.maximum(tau, -tau_max), tau_max)
    return tau + 0.0


def batch_sig(x: FloatArray, r: float) -> FloatArray:
    """sig^r(x) = |x|^r sign(x) per entry (r > 0; 0 at x = 0)."""
    return np.sign(x) * np.abs(x) ** r


def nominal_torque(
    c0: FloatArray,
    physical: bool,
    q1: FloatArray,
    q2: FloatArray,
    dq1: FloatArray,
    dq2: FloatArray,
    v1: FloatArray,
    v2: FloatArray,
) -> tuple[FloatArray, FloatArray]:
    """τ = M0(q) v + C0(q, q̇) q̇ + G0(q) per run [N m] (``common.computed_torque`` order)."""
    m11, m12, m22, b1, b2 = batch_terms(c0, physical, q1, q2, dq1, dq2)
    return b1 + m11 * v1 + m12 * v2, b2 + m12 * v1 + m22 * v2


# ----------------------------------------------------------------------------- the kernels
def tvsmc_batch_law(
    c0: FloatArray,
    physical: bool,
    q1: FloatArray,
    q2: FloatArray,
    dq1: FloatArray,
    dq2: FloatArray,
    e11: FloatArray,
    e12: FloatArray,
    e21: FloatArray,
    e22: FloatArray,
    ddqd1: float,
    ddqd2: float,
    A1: FloatArray,
    A2: FloatArray,
    K1: float,
    K2: float,
    b0: Any,
    b1: Any,
    b2: Any,
    t_rel: float,
    tf: float,
    n: float,
    p: float,
    delta: float,
    eta: float,
    sw_code: int,
    eps: float,
    rho: float,
    norm_code: int,
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
    """RTVSMC/ATVSMC law (eqs 52-55, 57-60) for every run, before saturation.

    ``b0, b1, b2`` are the bounds d (floats, RTVSMC) or the estimates d̂ ((R,) arrays, ATVSMC);
    ``A1, A2`` the forcing coefficients of eq 14 [rad/s]; ``t_rel`` = t - t0 [s].

    Returns
    -------
    tau1, tau2 : (R,) law output before saturation [N m]
    qn : (R,) ‖q‖ [rad]
    dqn2 : (R,) ‖q̇‖² [rad^2/s^2]
    g : (R,) ‖M0⁻¹‖ |s|₁, the common factor of the adaptation rates of eqs 61-63
    """
    T, chi = regularised_horizon(t_rel, tf, delta)
    phi, dphi = forcing_profile(t_rel, tf, p)
    m11, m12, m22, h1, h2 = batch_terms(c0, physical, q1, q2, dq1, dq2)
    if norm_code == 0:
        lam_min = 0.5 * (m11 + m22) - np.sqrt(0.25 * (m11 - m22) * (m11 - m22) + m12 * m12)
        minv = 1.0 / lam_min
    else:
        det = m11 * m22 - m12 * m12
        minv = np.sqrt(m11 * m11 + 2.0 * m12 * m12 + m22 * m22) / det
    qn = np.sqrt(q1 * q1 + q2 * q2)
    dqn2 = dq1 * dq1 + dq2 * dq2
    gain = minv * (b0 + b1 * qn + b2 * dqn2)
    s1 = e21 + n * e11 / T - A1 * phi
    s2 = e22 + n * e12 / T - A2 * phi
    ge = gain + eta
    v1 = (
        ddqd1
        - n * e21 / T
        - chi * n * e11 / (T * T)
        + A1 * dphi
        - K1 * s1
        - ge * batch_switch(s1, sw_code, eps, rho)
    )
    v2 = (
        ddqd2
        - n * e22 / T
        - chi * n * e12 / (T * T)
        + A2 * dphi
        - K2 * s2
        - ge * batch_switch(s2, sw_code, eps, rho)
    )
    tau1 = h1 + m11 * v1 + m12 * v2
    tau2 = h2 + m12 * v1 + m22 * v2
    return tau1, tau2, qn, dqn2, minv * (np.abs(s1) + np.abs(s2))


def ctpd_batch_law(
    c0: FloatArray,
    physical: bool,
    q1: FloatArray,
    q2: FloatArray,
    dq1: FloatArray,
    dq2: FloatArray,
    e11: FloatArray,
    e12: FloatArray,
    e21: FloatArray,
    e22: FloatArray,
    ddqd1: float,
    ddqd2: float,
    Kp1: float,
    Kp2: float,
    Kd1: float,
    Kd2: float,
) -> tuple[FloatArray, FloatArray]:
    """Computed-torque PD τ = M0 (q̈d - Kd e2 - Kp e1) + C0 q̇ + G0 per run [N m]."""
    v1 = ddqd1 - Kd1 * e21 - Kp1 * e11
    v2 = ddqd2 - Kd2 * e22 - Kp2 * e12
    return nominal_torque(c0, physical, q1, q2, dq1, dq2, v1, v2)


def anftsmc_batch_law(
    c0: FloatArray,
    physical: bool,
    q1: FloatArray,
    q2: FloatArray,
    dq1: FloatArray,
    dq2: FloatArray,
    e11: FloatArray,
    e12: FloatArray,
    e21: FloatArray,
    e22: FloatArray,
    ddqd1: float,
    ddqd2: float,
    k11: float,
    k12: float,
    k21: float,
    k22: float,
    k1_: float,
    k2_: float,
    alpha: float,
    beta: float,
    bh: FloatArray,
    eta: float,
    sw_code: int,
    eps: float,
    rho: float,
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
    """ANFTSMC law (eqs 78-79) per run: (τ1, τ2 [N m], ‖q‖, ‖q̇‖², Σ_j |s_j| |e2_j|^(β-1)).

    ``k11, k12`` are k1 of joints 1, 2; ``k21, k22`` k2; ``k1_, k2_`` the reaching gain k;
    ``bh`` (3, R) the estimates b̂.
    """
    qn = np.sqrt(q1 * q1 + q2 * q2)
    dqn2 = dq1 * dq1 + dq2 * dq2
    gain = bh[0] + bh[1] * qn + bh[2] * dqn2
    s1 = e11 + k11 * batch_sig(e11, alpha) + k21 * batch_sig(e21, beta)
    s2 = e12 + k12 * batch_sig(e12, alpha) + k22 * batch_sig(e22, beta)
    eq1 = (
        batch_sig(e21, 2.0 - beta)
        * (1.0 + alpha * k11 * np.abs(e11) ** (alpha - 1.0))
        / (beta * k21)
    )
    eq2 = (
        batch_sig(e22, 2.0 - beta)
        * (1.0 + alpha * k12 * np.abs(e12) ** (alpha - 1.0))
        / (beta * k22)
    )
    ge = gain + eta
    v1 = ddqd1 - eq1 - k1_ * s1 - ge * batch_switch(s1, sw_code, eps, rho)
    v2 = ddqd2 - eq2 - k2_ * s2 - ge * batch_switch(s2, sw_code, eps, rho)
    weight = np.abs(s1) * np.abs(e21) ** (beta - 1.0) + np.abs(s2) * np.abs(e22) ** (beta - 1.0)
    tau1, tau2 = nominal_torque(c0, physical, q1, q2, dq1, dq2, v1, v2)
    return tau1, tau2, qn, dqn2, weight


def aitsmc_batch_law(
    c0: FloatArray,
    physical: bool,
    q1: FloatArray,
    q2: FloatArray,
    dq1: FloatArray,
    dq2: FloatArray,
    e11: FloatArray,
    e12: FloatArray,
    e21: FloatArray,
    e22: FloatArray,
    ddqd1: float,
    ddqd2: float,
    I1: FloatArray,
    I2: FloatArray,
    kk: FloatArray,
    a_hat: FloatArray,
    r2: float,
    r1: float,
    psi_e1: bool,
    uv_code: int,
    eps: float,
    mu: float,
    dead_zone: float,
    fb_sign: float,
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
    """AITSMC law (eqs 83-86) per run.

    ``kk`` (6,) = [k1_1, k1_2, k2_1, k2_2, k_1, k_2]; ``a_hat`` (7, R); ``I1, I2`` the
    integral states; ``fb_sign`` the sign of τ1's feedback term (-1 ``minus``, +1 ``plus``).
    Returns (τ1, τ2 [N m], I'1, I'2 [rad/s^2], Ψ (7, R), χ(s) [rad/s]).
    """
    g21 = batch_sig(e21, r2)
    g22 = batch_sig(e22, r2)
    g11 = batch_sig(e11, r1)
    g12 = batch_sig(e12, r1)
    f1 = kk[0] * g21 + kk[2] * g11
    f2 = kk[1] * g22 + kk[3] * g12
    s1 = e21 + I1
    s2 = e22 + I2
    s_norm = np.sqrt(s1 * s1 + s2 * s2)
    dq_norm = np.sqrt(dq1 * dq1 + dq2 * dq2)
    psi = np.empty((7, q1.shape[0]))
    psi[0] = 1.0
    psi[1] = 1.0 + np.sqrt(q1 * q1 + q2 * q2)
    psi[2] = 1.0 + dq_norm
    psi[3] = 1.0 + dq_norm * dq_norm
    psi[4] = 1.0 + np.sqrt(g21 * g21 + g22 * g22)
    if psi_e1:
        psi[5] = 1.0 + np.sqrt(g11 * g11 + g12 * g12)
    else:
        x1 = batch_sig(e21, r1)
        x2 = batch_sig(e22, r1)
        psi[5] = 1.0 + np.sqrt(x1 * x1 + x2 * x2)
    psi[6] = 1.0 + s_norm
    gain = psi[0] * a_hat[0]
    for j in range(1, 7):
        gain = gain + psi[j] * a_hat[j]
    den = s_norm if uv_code == 0 else s_norm + eps
    pos = den > 0.0
    safe = np.where(pos, den, 1.0)
    u1 = np.where(pos, s1 / safe, 0.0)
    u2 = np.where(pos, s2 / safe, 0.0)
    v1 = ddqd1 + fb_sign * f1 - kk[4] * s1 - gain * u1
    v2 = ddqd2 + fb_sign * f2 - kk[5] * s2 - gain * u2
    tau1, tau2 = nominal_torque(c0, physical, q1, q2, dq1, dq2, v1, v2)
    chi = np.where(s_norm > dead_zone, s_norm + mu, 0.0)
    return tau1, tau2, f1, f2, psi, chi


# ----------------------------------------------------------------------------- the objects
class BatchLaw(ABC):
    """A tracking law stepping R runs at once; arms all runs at its first step (t0).

    Parameters
    ----------
    config : dataclass
        The scalar controller's config (e.g. :class:`TVSMCConfig`), same options and defaults.
    nominal : TwoLinkParams
        The controller's model M0, C0, G0 (same for every run).
    n_runs : int
        R.
    """

    mode: str = ""

    def __init__(self, config: Any, nominal: TwoLinkParams, n_runs: int) -> None:
        if isinstance(n_runs, bool) or not isinstance(n_runs, int) or n_runs < 1:
            raise ConfigError("n_runs", n_runs, "must be an integer >= 1")
        self.config = config
        self.n_runs = n_runs
        self.c0 = arm_constants(nominal.as_array())
        self.physical = nominal.gravity_form == "physical"
        self.t0: float | None = None
        self.t_prev: float | None = None
        sat = getattr(config, "saturation", "none")
        self._sat = SATURATION_CODES[sat]
        self._tau_max = float(getattr(config, "tau_max", math.inf))

    def step(
        self,
        t: float,
        q1: FloatArray,
        q2: FloatArray,
        dq1: FloatArray,
        dq2: FloatArray,
        ref: RefSample,
    ) -> tuple[FloatArray, FloatArray]:
        """One control step of every run at sample time ``t`` [s].

        Parameters
        ----------
        t : float
            Sample time [s].
        q1, q2, dq1, dq2 : ndarray, shape (R,)
            Measured joint angles [rad] and velocities [rad/s].
        ref : tuple of 6 float
            Reference (q_d [rad], q̇_d [rad/s], q̈_d [rad/s^2]) per joint, see :data:`RefSample`.

        Returns
        -------
        tuple of ndarray
            Saturated commands (τ1, τ2) [N m] to hold until the next sample.
        """
        e11 = q1 - ref[0]
        e12 = q2 - ref[1]
        e21 = dq1 - ref[2]
        e22 = dq2 - ref[3]
        if self.t0 is None:
            self.t0 = t
            self._arm(e11, e12, e21, e22)
        step = 0.0
        if self.t_prev is not None:
            dt = t - self.t_prev
            if dt > 0.0:
                step = min(dt, self._adapt_dt_max())
        self.t_prev = t
        tau1, tau2 = self._law(t, t - self.t0, step, q1, q2, dq1, dq2, e11, e12, e21, e22, ref)
        return (
            batch_saturate(tau1, self._sat, self._tau_max),
            batch_saturate(tau2, self._sat, self._tau_max),
        )

    def _adapt_dt_max(self) -> float:
        return float(getattr(self.config, "adapt_dt_max", math.inf))

    def _arm(self, e11: FloatArray, e12: FloatArray, e21: FloatArray, e22: FloatArray) -> None:  # noqa: B027
        """Hook: law-specific setup at t0 (e.g. eq 14)."""

    @abstractmethod
    def _law(
        self,
        t: float,
        t_rel: float,
        step: float,
        q1: FloatArray,
        q2: FloatArray,
        dq1: FloatArray,
        dq2: FloatArray,
        e11: FloatArray,
        e12: FloatArray,
        e21: FloatArray,
        e22: FloatArray,
        ref: RefSample,
    ) -> tuple[FloatArray, FloatArray]:
        """Advance internal states by ``step`` [s] (0 at t0), return τ before saturation."""


def _estimate_rates(
    lam: FloatArray, weight: FloatArray, qn: FloatArray, dqn2: FloatArray
) -> FloatArray:
    """(3, R) rates of the bound estimates, λi · weight · φi with φ = [1, ‖q‖, ‖q̇‖²]
    (ATVSMC eqs 61-63, ANFTSMC eqs 80-82; the batched form of ``adaptation_rate``)."""
    rate = np.empty((3, weight.shape[0]))
    rate[0] = lam[0] * weight * 1.0
    rate[1] = lam[1] * weight * qn
    rate[2] = lam[2] * weight * dqn2
    return rate


class BatchTVSMC(BatchLaw):
    """RTVSMC (``adaptive=False``) or ATVSMC (``adaptive=True``) for R runs."""

    def __init__(
        self, config: TVSMCConfig, nominal: TwoLinkParams, n_runs: int, adaptive: bool
    ) -> None:
        super().__init__(config, nominal, n_runs)
        self.adaptive = adaptive
        self.mode = "atvsmc" if adaptive else "rtvsmc"
        K = config.gain_vector(2)
        self._K = (float(K[0]), float(K[1]))
        self._sw = SWITCHING_CODES[config.switching]
        self._norm = INVERSE_NORMS.index(config.inverse_norm)
        self._lam = np.array(config.lambda_gains)
        self.A1 = np.zeros(n_runs)
        self.A2 = np.zeros(n_runs)
        self.d_hat = np.repeat(np.array(config.d_hat_init)[:, None], n_runs, axis=1)
        self._rate = np.zeros((3, n_runs))

    def _arm(self, e11: FloatArray, e12: FloatArray, e21: FloatArray, e22: FloatArray) -> None:
        c = self.config
        T0 = c.tf if c.tf > c.delta else c.delta
        self.A1 = e21 + c.n * e11 / T0
        self.A2 = e22 + c.n * e12 / T0

    def _law(
        self,
        t: float,
        t_rel: float,
        step: float,
        q1: FloatArray,
        q2: FloatArray,
        dq1: FloatArray,
        dq2: FloatArray,
        e11: FloatArray,
        e12: FloatArray,
        e21: FloatArray,
        e22: FloatArray,
        ref: RefSample,
    ) -> tuple[FloatArray, FloatArray]:
        c = self.config
        if self.adaptive and step > 0.0:
            self.d_hat = np.minimum(self.d_hat + step * self._rate, c.d_hat_max)
        # ATVSMC: the per-run estimates d̂ (3, R); RTVSMC: the fixed bounds d (3 floats).
        b = self.d_hat if self.adaptive else c.d_bounds
        tau1, tau2, qn, dqn2, g = tvsmc_batch_law(
            self.c0,
            self.physical,
            q1,
            q2,
            dq1,
            dq2,
            e11,
            e12,
            e21,
            e22,
            ref[4],
            ref[5],
            self.A1,
            self.A2,
            self._K[0],
            self._K[1],
            b[0],
            b[1],
            b[2],
            t_rel,
            c.tf,
            c.n,
            c.p,
            c.delta,
            c.eta,
            self._sw,
            c.epsilon,
            c.rho,
            self._norm,
        )
        if self.adaptive:
            self._rate = _estimate_rates(self._lam, g, qn, dqn2)
        return tau1, tau2


class BatchCTPD(BatchLaw):
    """Computed-torque PD for R runs (no internal state)."""

    mode = "ctpd"

    def __init__(self, config: CTPDConfig, nominal: TwoLinkParams, n_runs: int) -> None:
        super().__init__(config, nominal, n_runs)
        self._Kp = per_joint("Kp", config.Kp, 2)
        self._Kd = per_joint("Kd", config.Kd, 2)

    def _law(
        self,
        t: float,
        t_rel: float,
        step: float,
        q1: FloatArray,
        q2: FloatArray,
        dq1: FloatArray,
        dq2: FloatArray,
        e11: FloatArray,
        e12: FloatArray,
        e21: FloatArray,
        e22: FloatArray,
        ref: RefSample,
    ) -> tuple[FloatArray, FloatArray]:
        Kp, Kd = self._Kp, self._Kd
        return ctpd_batch_law(
            self.c0,
            self.physical,
            q1,
            q2,
            dq1,
            dq2,
            e11,
            e12,
            e21,
            e22,
            ref[4],
            ref[5],
            float(Kp[0]),
            float(Kp[1]),
            float(Kd[0]),
            float(Kd[1]),
        )


class BatchANFTSMC(BatchLaw):
    """ANFTSMC of ref [24] for R runs; b̂ is (3, R)."""

    mode = "anftsmc"

    def __init__(self, config: ANFTSMCConfig, nominal: TwoLinkParams, n_runs: int) -> None:
        super().__init__(config, nominal, n_runs)
        self._k1 = per_joint("k1", config.k1, 2)
        self._k2 = per_joint("k2", config.k2, 2)
        self._k = per_joint("k", config.k, 2)
        self._sw = SWITCHING_CODES[config.switching]
        self._lam = np.array(config.lambda_gains)
        self.b_hat = np.repeat(np.array(config.b_hat_init)[:, None], n_runs, axis=1)
        self._rate = np.zeros((3, n_runs))

    def _law(
        self,
        t: float,
        t_rel: float,
        step: float,
        q1: FloatArray,
        q2: FloatArray,
        dq1: FloatArray,
        dq2: FloatArray,
        e11: FloatArray,
        e12: FloatArray,
        e21: FloatArray,
        e22: FloatArray,
        ref: RefSample,
    ) -> tuple[FloatArray, FloatArray]:
        c = self.config
        if step > 0.0:
            self.b_hat = np.minimum(self.b_hat + step * self._rate, c.b_hat_max)
        k1, k2, k = self._k1, self._k2, self._k
        tau1, tau2, qn, dqn2, weight = anftsmc_batch_law(
            self.c0,
            self.physical,
            q1,
            q2,
            dq1,
            dq2,
            e11,
            e12,
            e21,
            e22,
            ref[4],
            ref[5],
            float(k1[0]),
            float(k1[1]),
            float(k2[0]),
            float(k2[1]),
            float(k[0]),
            float(k[1]),
            c.alpha,
            c.beta,
            self.b_hat,
            c.eta,
            self._sw,
            c.epsilon,
            c.rho,
        )
        self._rate = _estimate_rates(self._lam, weight, qn, dqn2)
        return tau1, tau2


class BatchAITSMC(BatchLaw):
    """AITSMC of ref [50] for R runs; Â is (7, R), the integral I is (2, R)."""

    mode = "aitsmc"

    def __init__(self, config: AITSMCConfig, nominal: TwoLinkParams, n_runs: int) -> None:
        super().__init__(config, nominal, n_runs)
        k1 = per_joint("k1", config.k1, 2)
        k2 = per_joint("k2", config.k2, 2)
        k = per_joint("k", config.k, 2)
        self._kk = np.array([k1[0], k1[1], k2[0], k2[1], k[0], k[1]])
        self._gamma = per_joint("gamma", config.gamma, N_PSI)
        self._r2, self._r1 = config.exponents
        self._uv = UNIT_VECTOR_CODES[config.unit_vector]
        a0 = per_joint("a_hat_init", config.a_hat_init, N_PSI)
        self.a_hat = np.repeat(a0[:, None], n_runs, axis=1)
        self.integral = np.zeros((2, n_runs))
        self._f = np.zeros((2, n_runs))
        self._rate = np.zeros((N_PSI, n_runs))

    def _arm(self, e11: FloatArray, e12: FloatArray, e21: FloatArray, e22: FloatArray) -> None:
        if self.config.integral_init == "cancel":
            self.integral = np.stack([-e21, -e22])
        else:
            self.integral = np.zeros((2, self.n_runs))
        self._f = np.zeros((2, self.n_runs))

    def _law(
        self,
        t: float,
        t_rel: float,
        step: float,
        q1: FloatArray,
        q2: FloatArray,
        dq1: FloatArray,
        dq2: FloatArray,
        e11: FloatArray,
        e12: FloatArray,
        e21: FloatArray,
        e22: FloatArray,
        ref: RefSample,
    ) -> tuple[FloatArray, FloatArray]:
        c = self.config
        if step > 0.0:
            self.integral = self.integral + step * self._f
            self.a_hat = np.minimum(self.a_hat + step * self._rate, c.a_hat_max)
        tau1, tau2, f1, f2, psi, chi = aitsmc_batch_law(
            self.c0,
            self.physical,
            q1,
            q2,
            dq1,
            dq2,
            e11,
            e12,
            e21,
            e22,
            ref[4],
            ref[5],
            self.integral[0],
            self.integral[1],
            self._kk,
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
        self._f = np.stack([f1, f2])
        self._rate = self._gamma[:, None] * psi * chi
        return tau1, tau2


#: Modes with a batched law.
BATCH_MODES = ("rtvsmc", "atvsmc", "ctpd", "anftsmc", "aitsmc")

_TVSMC_OPTIONS = frozenset(
    "tf n p delta K eta d_bounds lambda_gains d_hat_init d_hat_max adapt_dt_max switching "
    "epsilon rho saturation tau_max inverse_norm".split()
)
#: Config options each batched law implements. An option the scalar law gained later is
#: refused by :func:`build_batch_law` when set to a non-default value (never silently ignored);
#: ``test_batch.py`` fails as soon as the lists and the config classes differ.
HANDLED_OPTIONS: dict[str, frozenset[str]] = {
    "rtvsmc": _TVSMC_OPTIONS,
    "atvsmc": _TVSMC_OPTIONS,
    "ctpd": frozenset("Kp Kd saturation tau_max".split()),
    "anftsmc": frozenset(
        "alpha beta k1 k2 k eta lambda_gains b_hat_init b_hat_max adapt_dt_max switching "
        "epsilon rho saturation tau_max".split()
    ),
    "aitsmc": frozenset(
        "exponent_pair k1 k2 k gamma a_hat_init a_hat_max mu a_hat_dead_zone unit_vector "
        "boundary_epsilon psi_error feedback_sign integral_init adapt_dt_max saturation "
        "tau_max".split()
    ),
}


def unhandled_options(mode: str, config: Any) -> list[str]:
    """Options of ``config`` that the batched law of ``mode`` does not implement and that
    differ from their defaults."""
    default = type(config)()
    return sorted(
        f.name
        for f in fields(config)
        if f.name not in HANDLED_OPTIONS[mode]
        and getattr(config, f.name) != getattr(default, f.name)
    )


def build_batch_law(
    mode: str, nominal: TwoLinkParams, n_runs: int, config: Mapping[str, Any] | Any | None = None
) -> BatchLaw:
    """The batched law of ``mode`` for R = ``n_runs`` runs.

    Parameters
    ----------
    mode : str
        One of :data:`BATCH_MODES`.
    nominal : TwoLinkParams
        The controller's model (same gravity form as the plant).
    n_runs : int
        Number of runs R.
    config : config object or mapping, optional
        As for :func:`~tvsmc_ros.core.controllers.build_controller` (default: the paper's).

    Raises
    ------
    ConfigError
        On an unknown mode, an invalid option, or an option the batched law does not implement
        set to a non-default value.
    """
    if mode not in BATCH_MODES:
        raise ConfigError("mode", mode, f"must be one of {', '.join(BATCH_MODES)}")
    cfg_cls = CONTROLLERS[mode][1]
    if config is None:
        cfg = cfg_cls()
    elif isinstance(config, cfg_cls):
        cfg = config
    elif isinstance(config, Mapping):
        cfg = cfg_cls.from_mapping(config)
    else:
        raise ConfigError("config", config, f"must be a {cfg_cls.__name__} or a mapping")
    missing = unhandled_options(mode, cfg)
    if missing:
        raise ConfigError(
            "config",
            ", ".join(missing),
            f"not implemented by the batched {mode} law (batch_laws.py)",
        )
    if mode in ("rtvsmc", "atvsmc"):
        return BatchTVSMC(cfg, nominal, n_runs, adaptive=mode == "atvsmc")
    if mode == "ctpd":
        return BatchCTPD(cfg, nominal, n_runs)
    if mode == "anftsmc":
        return BatchANFTSMC(cfg, nominal, n_runs)
    return BatchAITSMC(cfg, nominal, n_runs)
