"""The simulated plant: true arm + disturbance + RK4 + actuator limit.

This is exactly what the plant node runs and what the offline simulator runs, so both produce
the same trajectory. The actuator limit is a hard clip at ``effort_limit`` [N m] (a property of
the motor, separate from the controller's own saturation law); the applied torque is returned.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from tvsmc_ros.core.config import ConfigError, cap, finite, vector
from tvsmc_ros.core.disturbance import Disturbance
from tvsmc_ros.core.integrators import rk4_generic, rk4_two_link
from tvsmc_ros.core.jit import njit
from tvsmc_ros.core.models import RobotModel, TwoLinkArm

FloatArray = NDArray[np.float64]


@njit
def all_finite(tau: FloatArray) -> bool:
    """True when every entry of ``tau`` is finite."""
    for i in range(tau.shape[0]):  # noqa: SIM110 - an explicit loop compiles in numba
        if not math.isfinite(tau[i]):
            return False
    return True


@njit
def clip_array(tau: FloatArray, limit: float) -> FloatArray:
    """``clip(tau, -limit, limit)`` element-wise [N m] (``limit`` may be inf)."""
    out = np.empty(tau.shape[0])
    for i in range(tau.shape[0]):  # noqa: SIM110 - an explicit loop compiles in numba
        out[i] = min(max(tau[i], -limit), limit)
    return out


class Plant:
    """A robot model integrated with fixed-step RK4 under a zero-order-held torque.

    Parameters
    ----------
    model : RobotModel
        The true plant (e.g. ``TwoLinkArm.true_plant()``).
    disturbance : Disturbance
        External torque τ_d(t) added to the applied torque (2-joint eq 77).
    step_ns : int
        RK4 step [ns]; must divide every interval passed to :meth:`advance`.
    effort_limit : float
        Actuator clip [N m] (inf: none).
    q0, dq0 : sequence of float, optional
        Initial joint positions [rad] and velocities [rad/s] (zeros by default).

    Raises
    ------
    ConfigError
        On an invalid argument (the message names the argument, its value and the rule).
    """

    def __init__(
        self,
        model: RobotModel,
        disturbance: Disturbance | None = None,
        *,
        step_ns: int = 100_000,
        effort_limit: float = math.inf,
        q0: Sequence[float] | None = None,
        dq0: Sequence[float] | None = None,
    ) -> None:
        if not isinstance(model, RobotModel):
            raise ConfigError("model", model, "must be a RobotModel (M, C q̇, G, forward_dynamics)")
        n_j = getattr(model, "n_joints", None)
        if isinstance(n_j, bool) or not isinstance(n_j, int) or n_j < 1:
            raise ConfigError("model.n_joints", n_j, "must be an integer >= 1")
        if disturbance is not None and not isinstance(disturbance, Disturbance):
            raise ConfigError("disturbance", disturbance, "must be a Disturbance or None")
        if isinstance(step_ns, bool) or not isinstance(step_ns, int) or step_ns <= 0:
            raise ConfigError("integration_step", step_ns, "must be a positive number of ns")
        limit = cap("effort_limit", effort_limit)
        self.model = model
        self.disturbance = disturbance if disturbance is not None else Disturbance(enabled=False)
        if self.disturbance.enabled and model.n_joints != 2:
            raise ConfigError("disturbance.enabled", True, "eq 77 is defined for 2 joints")
        self.step_ns = step_ns
        self.effort_limit = limit
        n = model.n_joints
        self.q = np.zeros(n)
        self.dq = np.zeros(n)
        self.reset(q0 if q0 is not None else [0.0] * n, dq0 if dq0 is not None else [0.0] * n)
        # the nominal arm integrates in one compiled kernel (rk4_two_link)
        self._arm = model if type(model) is TwoLinkArm else None

    def reset(self, q0: Sequence[float], dq0: Sequence[float]) -> None:
        """Set the state [rad, rad/s]."""
        n = self.model.n_joints
        self.q = np.array(vector("initial_q", q0, length=n))
        self.dq = np.array(vector("initial_dq", dq0, length=n))

    def actuator(self, tau_cmd: FloatArray) -> FloatArray:
        """Applied torque: the command clipped at ±effort_limit [N m]."""
        return clip_array(np.asarray(tau_cmd, dtype=np.float64), self.effort_limit)

    def advance(self, t_ns: int, duration_ns: int, tau_cmd: FloatArray) -> FloatArray:
        """Integrate from ``t_ns`` over ``duration_ns`` holding ``tau_cmd``; return applied τ.

        Parameters
        ----------
        t_ns : int
            Start of the interval [ns] (the disturbance is evaluated at absolute time).
        duration_ns : int
            Length of the interval [ns], a whole number of RK4 steps (0 is allowed).
        tau_cmd : array_like, shape (n,)
            Commanded torque [N m], held constant over the interval (zero-order hold).

        Returns
        -------
        ndarray, shape (n,)
            The applied torque [N m]: the command clipped at ±effort_limit.

        Raises
        ------
        ValueError
            On a non-finite command (never integrates NaN), a wrong shape or an interval that
            is not a whole number of RK4 steps.
        """
        if (
            isinstance(duration_ns, bool)
            or not isinstance(duration_ns, int)
            or duration_ns < 0
            or duration_ns % self.step_ns != 0
        ):
            raise ValueError(
                f"interval {duration_ns} ns is not a whole number of {self.step_ns} ns steps"
            )
        tau = tau_cmd if type(tau_cmd) is np.ndarray else np.asarray(tau_cmd, dtype=np.float64)
        if tau.shape != (self.model.n_joints,) or not all_finite(tau):
            raise ValueError(f"torque command must be {self.model.n_joints} finite values")
        applied = clip_array(tau, self.effort_limit)
        n_sub = duration_ns // self.step_ns
        if self._arm is not None:
            x = np.empty(4)
            x[:2] = self.q
            x[2:] = self.dq
            x = rk4_two_link(
                self._arm.packed,
                self.disturbance.effective_scale,
                x,
                t_ns,
                self.step_ns,
                n_sub,
                float(applied[0]),
                float(applied[1]),
            )
            # x is a fresh array: the views below alias nothing a caller holds
            self.q = x[:2]
            self.dq = x[2:]
        else:
            n = self.model.n_joints
            dist = self.disturbance if self.disturbance.enabled else (lambda t: np.zeros(n))
            self.q, self.dq = rk4_generic(
                self.model.forward_dynamics,
                dist,
                self.q,
                self.dq,
                t_ns,
                self.step_ns,
                n_sub,
                applied,
            )
        return applied

    def state(self) -> tuple[FloatArray, FloatArray]:
        """Copies of (q, q̇) [rad, rad/s]."""
        return self.q.copy(), self.dq.copy()


def check_state(q: FloatArray, dq: FloatArray) -> None:
    """Refuse a non-finite state (diverged integration)."""
    for name, v in (("q", q), ("dq", dq)):
        for i, x in enumerate(v):
            finite(f"{name}[{i}]", float(x))
