"""Controller interface shared by every tracking law.

A controller is a discrete-time object: :meth:`Controller.step` is called once per sample with
the measured state and the reference at that sample time, returns the torque to hold until the
next sample, and advances the controller's internal states (adaptive estimates, integrals) with
the time elapsed since the previous call. The manoeuvre start ``t0`` is explicit: the first step
arms it automatically and :meth:`Controller.request_rearm` re-arms it at the next step.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from tvsmc_ros.core.jit import njit
from tvsmc_ros.core.models import RobotModel

FloatArray = NDArray[np.float64]


def _vec(v: Any) -> FloatArray:
    """``v`` as a float64 ndarray (no copy when it already is one)."""
    if type(v) is np.ndarray and v.dtype == np.float64:
        return v
    return np.asarray(v, dtype=np.float64)


@njit
def all_finite1(a: FloatArray) -> bool:
    """True when every entry of ``a`` is finite (one pass, no temporaries)."""
    for i in range(a.shape[0]):  # noqa: SIM110 - an explicit loop compiles in numba
        if not math.isfinite(a[i]):
            return False
    return True


@njit
def all_finite5(a: FloatArray, b: FloatArray, c: FloatArray, d: FloatArray, e: FloatArray) -> bool:
    """True when every entry of the five 1-D arrays is finite (the step's single input check)."""
    return (
        all_finite1(a) and all_finite1(b) and all_finite1(c) and all_finite1(d) and all_finite1(e)
    )


@dataclass(frozen=True)
class ControllerOutput:
    """What one control step produced (units in brackets).

    Attributes
    ----------
    tau_cmd : (n,) saturated command to publish [N m]
    tau_unsat : (n,) law output before saturation [N m]
    e1, e2 : (n,) tracking errors q - q_d [rad], q̇ - q̇_d [rad/s]
    s : (n,) sliding variable [rad/s]
    z : (n,) forcing term [rad/s] (zeros for laws without one)
    saturated : (n,) bool, |tau_unsat| >= tau_max
    t_manoeuvre : time since the manoeuvre start t0 [s]
    scalars : extra named scalars for diagnostics (e.g. ``delta``, ``d0``)
    """

    tau_cmd: FloatArray
    tau_unsat: FloatArray
    e1: FloatArray
    e2: FloatArray
    s: FloatArray
    z: FloatArray
    saturated: NDArray[np.bool_]
    t_manoeuvre: float
    scalars: dict[str, float] = field(default_factory=dict)

    @classmethod
    def fast(
        cls,
        tau_cmd: FloatArray,
        tau_unsat: FloatArray,
        e1: FloatArray,
        e2: FloatArray,
        s: FloatArray,
        z: FloatArray,
        saturated: NDArray[np.bool_],
        t_manoeuvre: float,
        scalars: dict[str, float],
    ) -> ControllerOutput:
        """Same object as the constructor builds, without the frozen-dataclass ``__init__``
        overhead (about 4 µs of the controller's hot path); arguments in field order."""
        out = object.__new__(cls)
        out.__dict__.update(
            tau_cmd=tau_cmd,
            tau_unsat=tau_unsat,
            e1=e1,
            e2=e2,
            s=s,
            z=z,
            saturated=saturated,
            t_manoeuvre=t_manoeuvre,
            scalars=scalars,
        )
        return out


class Controller(ABC):
    """Base class: arming, re-arming and input checks around a concrete law."""

    #: Mode name (the controller node's ``mode`` parameter).
    mode: str = ""

    def __init__(self, model: RobotModel) -> None:
        self.model = model
        self.n_joints = model.n_joints
        self.t0: float | None = None
        self._rearm_pending = False

    @property
    def armed(self) -> bool:
        """True once the manoeuvre start t0 is set."""
        return self.t0 is not None

    def request_rearm(self) -> None:
        """Re-arm the manoeuvre at the next step, from the state measured then."""
        self._rearm_pending = True

    def arm(self, t0: float, e1: FloatArray, e2: FloatArray) -> None:
        """Start a manoeuvre at ``t0`` [s] from errors ``e1``, ``e2`` (law-specific setup)."""
        self.t0 = float(t0)
        self._rearm_pending = False
        self._on_arm(e1, e2)

    def _on_arm(self, e1: FloatArray, e2: FloatArray) -> None:  # noqa: B027 - optional hook
        """Hook for laws that set coefficients at arming (eq 14)."""

    def step(
        self,
        t: float,
        q: FloatArray,
        dq: FloatArray,
        qd: FloatArray,
        dqd: FloatArray,
        ddqd: FloatArray,
    ) -> ControllerOutput:
        """One control step at time ``t`` [s].

        Parameters
        ----------
        t : float
            Sample time [s].
        q, dq : array_like, shape (n,)
            Measured joint positions [rad] and velocities [rad/s].
        qd, dqd, ddqd : array_like, shape (n,)
            Reference position [rad], velocity [rad/s] and acceleration [rad/s^2] at ``t``.

        Returns
        -------
        ControllerOutput
            The command to hold until the next sample and the step's diagnostics.

        Raises
        ------
        ValueError
            On a wrong shape or a non-finite input (checked before any state changes).
        FloatingPointError
            When the law produced a non-finite torque.
        """
        n = self.n_joints
        q, dq, qd, dqd, ddqd = _vec(q), _vec(dq), _vec(qd), _vec(dqd), _vec(ddqd)
        for name, v in (("q", q), ("dq", dq), ("qd", qd), ("dqd", dqd), ("ddqd", ddqd)):
            if v.shape != (n,):
                raise ValueError(f"{name} has shape {v.shape}, the model has {n} joints")
        if not (math.isfinite(t) and all_finite5(q, dq, qd, dqd, ddqd)):
            raise ValueError("non-finite controller input (NaN or inf)")
        e1 = q - qd
        e2 = dq - dqd
        if self.t0 is None or self._rearm_pending:
            self.arm(t, e1, e2)
        assert self.t0 is not None
        out = self._law(t, t - self.t0, q, dq, e1, e2, ddqd)
        if not all_finite1(_vec(out.tau_cmd).ravel()):
            raise FloatingPointError(f"{self.mode}: non-finite torque computed")
        return out

    @abstractmethod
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
        """The control law proper."""

    def reset(self) -> None:
        """Forget the manoeuvre (and, in subclasses, internal states)."""
        self.t0 = None
        self._rearm_pending = False
