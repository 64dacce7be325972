"""Robot models: the interface the controllers use, and the 2-link arm of section 3.

Dynamics convention (eq 39/42): ``M(q) q̈ + C(q, q̇) q̇ + G(q) = τ + τ_d``, joint angles in rad,
torques in N m. ``bias(q, q̇) = C(q, q̇) q̇ + G(q)`` [N m].
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from tvsmc_ros.core.config import non_negative, one_of, positive
from tvsmc_ros.core.jit import njit

FloatArray = NDArray[np.float64]

#: Gravity forms of the 2-link arm: as printed in eq 74 (cos q2 in g1) or physical (cos q1).
GRAVITY_FORMS = ("printed", "physical")


@runtime_checkable
class RobotModel(Protocol):
    """What a controller needs of a robot: M, C q̇ and G for any joint count."""

    n_joints: int

    def mass_matrix(self, q: FloatArray) -> FloatArray:
        """Inertia matrix M(q), (n, n), kg m^2."""
        ...

    def coriolis(self, q: FloatArray, dq: FloatArray) -> FloatArray:
        """Centrifugal and Coriolis torque C(q, q̇) q̇, (n,), N m."""
        ...

    def gravity(self, q: FloatArray) -> FloatArray:
        """Gravity torque G(q), (n,), N m."""
        ...

    def terms(self, q: FloatArray, dq: FloatArray) -> tuple[FloatArray, FloatArray]:
        """(M(q), C(q, q̇) q̇ + G(q)) in one call (the controllers' hot path)."""
        ...

    def forward_dynamics(self, q: FloatArray, dq: FloatArray, tau: FloatArray) -> FloatArray:
        """Joint acceleration q̈ [rad/s^2] under total joint torque ``tau`` [N m]."""
        ...


@dataclass(frozen=True)
class TwoLinkParams:
    """Parameters of the planar 2-link arm (section 3, eq 74).

    Attributes
    ----------
    m1, m2 : float
        Link masses [kg] (point masses at the link tips).
    L1, L2 : float
        Link lengths [m].
    J1, J2 : float
        Joint-side inertias [kg m^2].
    g : float
        Gravity [m/s^2].
    gravity_form : str
        ``"printed"``: g1 uses cos q2 as printed in the paper (default of the paper scenario);
        ``"physical"``: g1 uses cos q1 (the physically consistent arm).
    """

    m1: float = 4.0
    m2: float = 2.0
    L1: float = 1.0
    L2: float = 0.5
    J1: float = 0.2
    J2: float = 0.2
    g: float = 9.81
    gravity_form: str = "printed"

    def __post_init__(self) -> None:
        for name in ("m1", "m2", "L1", "L2", "J1", "J2"):
            positive(name, getattr(self, name))
        non_negative("g", self.g)
        one_of("gravity_form", self.gravity_form, GRAVITY_FORMS)

    def perturbed(self, factor: float = 1.2) -> TwoLinkParams:
        """The 'true' plant of eq 76: m1, m2, J1, J2 each times ``factor``; lengths unchanged."""
        positive("factor", factor)
        return replace(
            self,
            m1=self.m1 * factor,
            m2=self.m2 * factor,
            J1=self.J1 * factor,
            J2=self.J2 * factor,
        )

    def as_array(self) -> FloatArray:
        """Packed parameters for the kernels: [m1, m2, L1, L2, J1, J2, g, gx]."""
        gx = 1.0 if self.gravity_form == "physical" else 0.0
        return np.array(
            [self.m1, self.m2, self.L1, self.L2, self.J1, self.J2, self.g, gx], dtype=np.float64
        )


@njit
def two_link_terms(
    prm: FloatArray, q1: float, q2: float, dq1: float, dq2: float
) -> tuple[float, float, float, float, float]:
    """Scalar kernel: (m11, m12, m22, b1, b2) with b = C q̇ + G of the 2-link arm (eq 74).

    C q̇ = [-h (2 q̇1 q̇2 + q̇2^2), h q̇1^2] with h = m2 L1 L2 sin q2 (Christoffel symbols of M;
    see NOTES.md). g1 = g ((m1 + m2) L1 cos qx + m2 L2 cos(q1 + q2)), qx = q2 (printed) or q1.
    """
    m1 = prm[0]
    m2 = prm[1]
    L1 = prm[2]
    L2 = prm[3]
    J1 = prm[4]
    J2 = prm[5]
    g = prm[6]
    c2 = math.cos(q2)
    a = m2 * L2 * L2
    b = m2 * L1 * L2
    m11 = (m1 + m2) * L1 * L1 + a + 2.0 * b * c2 + J1
    m12 = a + b * c2
    m22 = a + J2
    h = b * math.sin(q2)
    qx = q1 if prm[7] > 0.5 else q2
    c12 = math.cos(q1 + q2)
    b1 = -h * (2.0 * dq1 * dq2 + dq2 * dq2) + g * ((m1 + m2) * L1 * math.cos(qx) + m2 * L2 * c12)
    b2 = h * dq1 * dq1 + g * m2 * L2 * c12
    return m11, m12, m22, b1, b2


@njit
def two_link_accel(
    prm: FloatArray, q1: float, q2: float, dq1: float, dq2: float, u1: float, u2: float
) -> tuple[float, float]:
    """q̈ of the 2-link arm under total torque u (applied + disturbance) [rad/s^2].

    det M = m11 m22 - m12^2 >= J1 J2 > 0 for positive parameters (M is the point-mass inertia,
    positive semi-definite, plus diag(J1, J2)), so the division is safe.
    """
    m11, m12, m22, b1, b2 = two_link_terms(prm, q1, q2, dq1, dq2)
    r1 = u1 - b1
    r2 = u2 - b2
    det = m11 * m22 - m12 * m12
    return (m22 * r1 - m12 * r2) / det, (m11 * r2 - m12 * r1) / det


class TwoLinkArm:
    """The planar 2-link arm of section 3 as a :class:`RobotModel`."""

    n_joints = 2

    def __init__(self, params: TwoLinkParams | None = None) -> None:
        self.params = params if params is not None else TwoLinkParams()
        self.packed = self.params.as_array()

    @classmethod
    def nominal(cls, gravity_form: str = "printed") -> TwoLinkArm:
        """The controller's model M0, C0, G0 (nominal parameters of section 3)."""
        return cls(TwoLinkParams(gravity_form=gravity_form))

    @classmethod
    def true_plant(cls, gravity_form: str = "printed", factor: float = 1.2) -> TwoLinkArm:
        """The perturbed plant of eq 76 (+20 % on masses and inertias by default)."""
        return cls(TwoLinkParams(gravity_form=gravity_form).perturbed(factor))

    def terms(self, q: FloatArray, dq: FloatArray) -> tuple[FloatArray, FloatArray]:
        m11, m12, m22, b1, b2 = two_link_terms(self.packed, q[0], q[1], dq[0], dq[1])
        return np.array([[m11, m12], [m12, m22]]), np.array([b1, b2])

    def mass_matrix(self, q: FloatArray) -> FloatArray:
        return self.terms(q, np.zeros(2))[0]

    def coriolis(self, q: FloatArray, dq: FloatArray) -> FloatArray:
        return self.terms(q, dq)[1] - self.gravity(q)

    def gravity(self, q: FloatArray) -> FloatArray:
        return self.terms(q, np.zeros(2))[1]

    def forward_dynamics(self, q: FloatArray, dq: FloatArray, tau: FloatArray) -> FloatArray:
        a1, a2 = two_link_accel(self.packed, q[0], q[1], dq[0], dq[1], tau[0], tau[1])
        return np.array([a1, a2])
