"""Computed-torque PD: the everyday model-based baseline (not in the paper).

τ = M0 (q̈d - Kd e2 - Kp e1) + C0 q̇ + G0

With the exact model the error obeys ë1 + Kd ė1 + Kp e1 = 0 per joint: Kp = ωn², Kd = 2 ζ ωn.
Defaults Kp = 100 1/s², Kd = 20 1/s are ωn = 10 rad/s, ζ = 1 (critically damped; about 0.6 s to
2 % of an initial error, about 1 s to 0.05 %). The model error (+20 %) and the disturbance of the
paper scenario leave a residual error of order |M0⁻¹ (ΔM q̈ + ΔC q̇ + ΔG + τd)| / Kp.

There is no sliding variable in this law; the output's ``s`` is the filtered error
s = e2 + (Kp/Kd) e1 [rad/s] (the PD action divided by Kd: Kd e2 + Kp e1 = Kd s), for diagnostics
only, and ``z`` is zero. No internal state: every step is a pure function of the sample.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from tvsmc_ros.core.config import vector
from tvsmc_ros.core.controllers.base import Controller, ControllerOutput
from tvsmc_ros.core.controllers.common import (
    FloatArray,
    MappingConfig,
    apply_saturation,
    computed_torque,
    param,
    per_joint,
    validate_actuator,
)
from tvsmc_ros.core.jit import njit
from tvsmc_ros.core.models import RobotModel
from tvsmc_ros.core.saturation import SATURATION_CODES


@dataclass(frozen=True)
class CTPDConfig(MappingConfig):
    """Gains and options of the computed-torque PD.

    Attributes
    ----------
    Kp : tuple of float
        Position gain, one value or one per joint (default 100 = ωn², ωn = 10 rad/s) [1/s^2].
    Kd : tuple of float
        Velocity gain, one value or one per joint (default 20 = 2 ωn, ζ = 1) [1/s].
    saturation : str
        ``clip`` (default: a practical baseline never commands more than the actuator can
        give), ``smooth``, ``tanh`` or ``none``.
    tau_max : float
        Torque limit τmax [N m].

    Raises
    ------
    ConfigError
        At construction, naming the field, the value and the rule it broke.
    """

    Kp: tuple[float, ...] = field(
        default=(100.0,), metadata=param("position gain Kp (one or one per joint)", "1/s^2", 0.0)
    )
    Kd: tuple[float, ...] = field(
        default=(20.0,), metadata=param("velocity gain Kd (one or one per joint)", "1/s", 0.0)
    )
    saturation: str = field(
        default="clip", metadata=param("actuator saturation: smooth, tanh, clip or none")
    )
    tau_max: float = field(default=50.0, metadata=param("torque limit τmax", "N m", 0.0))

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "Kp", vector("Kp", self.Kp, minimum=0.0, strict=True))
        set_(self, "Kd", vector("Kd", self.Kd, minimum=0.0, strict=True))
        validate_actuator(self)


@njit
def ctpd_kernel(
    M0: FloatArray,
    h0: FloatArray,
    e1: FloatArray,
    e2: FloatArray,
    ddqd: FloatArray,
    Kp: FloatArray,
    Kd: FloatArray,
) -> tuple[FloatArray, FloatArray]:
    """Computed-torque PD for any joint count: (τ before saturation [N m], s [rad/s])."""
    nj = e1.shape[0]
    v = np.empty(nj)
    s = np.empty(nj)
    for i in range(nj):
        v[i] = ddqd[i] - Kd[i] * e2[i] - Kp[i] * e1[i]
        s[i] = e2[i] + Kp[i] / Kd[i] * e1[i]
    return computed_torque(M0, h0, v), s


class CTPD(Controller):
    """Computed-torque PD on the nominal model M0, C0, G0."""

    mode = "ctpd"

    def __init__(self, model: RobotModel, config: CTPDConfig | None = None) -> None:
        super().__init__(model)
        self.config = config if config is not None else CTPDConfig()
        self._apply(self.config)

    def _apply(self, cfg: CTPDConfig) -> None:
        self._Kp = per_joint("Kp", cfg.Kp, self.n_joints)
        self._Kd = per_joint("Kd", cfg.Kd, self.n_joints)
        self._sat = SATURATION_CODES[cfg.saturation]

    def reconfigure(self, config: CTPDConfig, *, rearm: bool) -> None:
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
        M0, h0 = self.model.terms(q, dq)
        tau, s = ctpd_kernel(M0, h0, e1, e2, ddqd, self._Kp, self._Kd)
        return ControllerOutput(
            tau_cmd=apply_saturation(tau, self._sat, c.tau_max),
            tau_unsat=tau,
            e1=e1,
            e2=e2,
            s=s,
            z=np.zeros(self.n_joints),
            saturated=np.abs(tau) >= c.tau_max,
            t_manoeuvre=t_rel,
            scalars={"tau_max": c.tau_max},
        )
