"""Toy robot models shared by the core tests (not a test module)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from tvsmc_ros.core.models import TwoLinkArm

FloatArray = NDArray[np.float64]


class DecoupledMasses:
    """n independent point masses on springs-free rails: M = diag(m), C q̇ = 0, G = m g0.

    A minimal :class:`~tvsmc_ros.core.models.RobotModel` for any joint count (constant M),
    with a constant 'gravity' load per joint [N m] so the law's G0 term is exercised.
    """

    def __init__(self, masses: tuple[float, ...] = (1.0, 2.0, 3.0), g0: float = 9.81) -> None:
        self.masses = np.array(masses, dtype=np.float64)
        self.n_joints = len(masses)
        self.g0 = g0

    def mass_matrix(self, q: FloatArray) -> FloatArray:
        return np.diag(self.masses)

    def coriolis(self, q: FloatArray, dq: FloatArray) -> FloatArray:
        return np.zeros(self.n_joints)

    def gravity(self, q: FloatArray) -> FloatArray:
        return self.masses * self.g0

    def terms(self, q: FloatArray, dq: FloatArray) -> tuple[FloatArray, FloatArray]:
        return self.mass_matrix(q), self.coriolis(q, dq) + self.gravity(q)

    def forward_dynamics(self, q: FloatArray, dq: FloatArray, tau: FloatArray) -> FloatArray:
        return (tau - self.gravity(q)) / self.masses


class GenericTwoLink(TwoLinkArm):
    """The 2-link arm through the generic code paths (a subclass is never fast-pathed)."""
