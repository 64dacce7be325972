"""The 2-link arm of section 3: M, C q̇, G as printed/derived, and their physical consistency.

C q̇ is derived from M by Christoffel symbols (NOTES.md); the checks here are the ones that
would catch a wrong C: the Christoffel matrix rebuilt from M by finite differences reproduces
``coriolis``, Ṁ - 2C is skew-symmetric, and energy is conserved (physical gravity, no
disturbance) up to the RK4 accuracy.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from tvsmc_ros.core.integrators import rk4_two_link
from tvsmc_ros.core.models import RobotModel, TwoLinkArm, TwoLinkParams

angles = st.floats(-math.pi, math.pi, allow_nan=False)
rates = st.floats(-5.0, 5.0, allow_nan=False)


def _printed_terms(p: TwoLinkParams, q: np.ndarray, dq: np.ndarray) -> tuple:
    """Eq 74 written out independently of the kernel (NOTES.md 'Plant')."""
    m1, m2, L1, L2, J1, J2, g = p.m1, p.m2, p.L1, p.L2, p.J1, p.J2, p.g
    c2 = math.cos(q[1])
    m11 = (m1 + m2) * L1**2 + m2 * L2**2 + 2 * m2 * L1 * L2 * c2 + J1
    m12 = m2 * L2**2 + m2 * L1 * L2 * c2
    m22 = m2 * L2**2 + J2
    h = m2 * L1 * L2 * math.sin(q[1])
    cq = np.array([-h * (2 * dq[0] * dq[1] + dq[1] ** 2), h * dq[0] ** 2])
    qx = q[0] if p.gravity_form == "physical" else q[1]
    G = g * np.array(
        [
            (m1 + m2) * L1 * math.cos(qx) + m2 * L2 * math.cos(q[0] + q[1]),
            m2 * L2 * math.cos(q[0] + q[1]),
        ]
    )
    return np.array([[m11, m12], [m12, m22]]), cq, G


def _dM(model: TwoLinkArm, q: np.ndarray, k: int, eps: float = 1e-6) -> np.ndarray:
    """∂M/∂q_k by central differences."""
    dqk = np.zeros(2)
    dqk[k] = eps
    return (model.mass_matrix(q + dqk) - model.mass_matrix(q - dqk)) / (2 * eps)


def _christoffel_C(model: TwoLinkArm, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
    """C_kj = Σ_i ½ (∂M_kj/∂q_i + ∂M_ki/∂q_j - ∂M_ij/∂q_k) q̇_i from M alone."""
    dM = [_dM(model, q, i) for i in range(2)]
    C = np.zeros((2, 2))
    for k in range(2):
        for j in range(2):
            C[k, j] = sum(0.5 * (dM[i][k, j] + dM[j][k, i] - dM[k][i, j]) * dq[i] for i in range(2))
    return C


def test_two_link_arm_is_a_robot_model() -> None:
    assert isinstance(TwoLinkArm(), RobotModel)
    assert TwoLinkArm.n_joints == 2


def test_nominal_and_true_plant_parameters() -> None:
    nom = TwoLinkArm.nominal().params
    assert (nom.m1, nom.m2, nom.L1, nom.L2, nom.J1, nom.J2, nom.g) == (
        4.0,
        2.0,
        1.0,
        0.5,
        0.2,
        0.2,
        9.81,
    )
    true = TwoLinkArm.true_plant().params
    assert (true.m1, true.m2, true.J1, true.J2) == pytest.approx((4.8, 2.4, 0.24, 0.24))
    assert (true.L1, true.L2) == (1.0, 0.5)  # lengths unchanged (eq 76)
    assert TwoLinkArm.true_plant("physical", 1.5).params.m1 == pytest.approx(6.0)
    assert TwoLinkArm.nominal().params.gravity_form == "printed"


@settings(max_examples=60, deadline=None)
@given(angles, angles, rates, rates, st.sampled_from(["printed", "physical"]))
def test_terms_match_eq74_written_out(
    q1: float, q2: float, w1: float, w2: float, form: str
) -> None:
    params = TwoLinkParams(gravity_form=form).perturbed(1.2)
    arm = TwoLinkArm(params)
    q, dq = np.array([q1, q2]), np.array([w1, w2])
    M, cq, G = _printed_terms(params, q, dq)
    M_k, h_k = arm.terms(q, dq)
    np.testing.assert_allclose(M_k, M, rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(h_k, cq + G, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(arm.mass_matrix(q), M, rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(arm.gravity(q), G, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(arm.coriolis(q, dq), cq, rtol=1e-9, atol=1e-9)
    # M symmetric positive definite, det >= J1 J2
    assert M_k[0, 1] == M_k[1, 0]
    assert np.linalg.det(M_k) >= params.J1 * params.J2 * (1 - 1e-12)
    assert np.all(np.linalg.eigvalsh(M_k) > 0)


def test_gravity_forms_differ_only_in_g1() -> None:
    q = np.array([0.3, 1.1])
    gp = TwoLinkArm.nominal("printed").gravity(q)
    gq = TwoLinkArm.nominal("physical").gravity(q)
    assert gp[1] == gq[1]
    assert gp[0] - gq[0] == pytest.approx(9.81 * 6.0 * (math.cos(1.1) - math.cos(0.3)))


@settings(max_examples=40, deadline=None)
@given(angles, angles, rates, rates)
@example(0.0, 1.5, 5.0, 4.0)  # once failed an absolute 1e-7 tolerance (FD error 1e-7 at 430)
def test_coriolis_is_the_christoffel_term_of_M(q1: float, q2: float, w1: float, w2: float) -> None:
    arm = TwoLinkArm.true_plant()
    q, dq = np.array([q1, q2]), np.array([w1, w2])
    C = _christoffel_C(arm, q, dq)
    tol = 1e-8 * (1.0 + dq @ dq)  # central differences (step 1e-6): ~1e-10 per unit of q̇²
    np.testing.assert_allclose(C @ dq, arm.coriolis(q, dq), atol=tol)
    # Ṁ - 2C is skew-symmetric (the property the Lyapunov proofs use)
    Mdot = sum(_dM(arm, q, k) * dq[k] for k in range(2))
    N = Mdot - 2 * C
    np.testing.assert_allclose(N + N.T, np.zeros((2, 2)), atol=tol)
    # and in the form that only needs C q̇: q̇ᵀ Ṁ q̇ = 2 q̇ᵀ C q̇
    assert dq @ Mdot @ dq == pytest.approx(2 * dq @ arm.coriolis(q, dq), abs=tol)


def test_a_wrong_coriolis_sign_would_fail_the_skew_check() -> None:
    # the check above is able to fail: flipping C breaks q̇ᵀ(Ṁ - 2C)q̇ = 0
    arm = TwoLinkArm.true_plant()
    q, dq = np.array([0.4, 1.0]), np.array([1.5, -2.0])
    Mdot = sum(_dM(arm, q, k) * dq[k] for k in range(2))
    assert abs(dq @ Mdot @ dq + 2 * dq @ arm.coriolis(q, dq)) > 1.0


def _energy(arm: TwoLinkArm, x: np.ndarray) -> float:
    """Kinetic + potential energy [J] of the physical-gravity arm; G = ∂P/∂q."""
    p = arm.params
    q, dq = x[:2], x[2:]
    P = p.g * ((p.m1 + p.m2) * p.L1 * math.sin(q[0]) + p.m2 * p.L2 * math.sin(q[0] + q[1]))
    return 0.5 * dq @ arm.mass_matrix(q) @ dq + P


def test_energy_balance_with_physical_gravity() -> None:
    # dE/dt = q̇ᵀτ: with τ constant, E(t) - E(0) = τᵀ (q(t) - q(0)) exactly
    arm = TwoLinkArm.true_plant("physical")
    tau = np.array([3.0, -1.5])
    x0 = np.array([0.3, 1.2, 1.0, -2.0])
    x = rk4_two_link(arm.packed, 0.0, x0, 0, 100_000, 20_000, tau[0], tau[1])  # 2 s at 0.1 ms
    work = tau @ (x[:2] - x0[:2])
    drift = (_energy(arm, x) - _energy(arm, x0)) - work
    assert abs(drift) < 1e-10, drift  # measured 1e-12 J
    assert abs(_energy(arm, x) - _energy(arm, x0)) > 1.0  # the check is not vacuous


def test_kinetic_energy_theorem_holds_for_printed_gravity_too() -> None:
    # d/dt(½ q̇ᵀ M q̇) = q̇ᵀ(τ - G) holds for any G when C is the Christoffel term: integrate
    # the power with the trapezoid rule on a fine grid
    arm = TwoLinkArm.true_plant("printed")
    tau = np.array([1.0, 0.5])
    x = np.array([0.3, 1.2, 1.0, -2.0])
    dt_ns, steps = 10_000, 50_000  # 0.5 s at 10 µs
    power_prev = x[2:] @ (tau - arm.gravity(x[:2]))
    ke0 = 0.5 * x[2:] @ arm.mass_matrix(x[:2]) @ x[2:]
    work = 0.0
    for k in range(0, steps, 100):
        x = rk4_two_link(arm.packed, 0.0, x, k * dt_ns, dt_ns, 100, tau[0], tau[1])
        power = x[2:] @ (tau - arm.gravity(x[:2]))
        work += 0.5 * (power + power_prev) * (100 * dt_ns / 1e9)
        power_prev = power
    ke = 0.5 * x[2:] @ arm.mass_matrix(x[:2]) @ x[2:]
    assert ke - ke0 == pytest.approx(work, abs=2e-3 * max(1.0, abs(work)))


def test_printed_gravity_is_not_a_gradient_field() -> None:
    # documents why the total-energy check needs the physical form: ∂G1/∂q2 != ∂G2/∂q1
    arm = TwoLinkArm.nominal("printed")
    q, e = np.array([0.3, 1.2]), 1e-6
    dG1_dq2 = (arm.gravity(q + [0, e])[0] - arm.gravity(q - [0, e])[0]) / (2 * e)
    dG2_dq1 = (arm.gravity(q + [e, 0])[1] - arm.gravity(q - [e, 0])[1]) / (2 * e)
    assert abs(dG1_dq2 - dG2_dq1) > 1.0
    phys = TwoLinkArm.nominal("physical")
    dG1_dq2 = (phys.gravity(q + [0, e])[0] - phys.gravity(q - [0, e])[0]) / (2 * e)
    dG2_dq1 = (phys.gravity(q + [e, 0])[1] - phys.gravity(q - [e, 0])[1]) / (2 * e)
    assert dG1_dq2 == pytest.approx(dG2_dq1, abs=1e-6)


@settings(max_examples=40, deadline=None)
@given(angles, angles, rates, rates, st.floats(-100, 100), st.floats(-100, 100))
def test_forward_dynamics_inverts_the_equation_of_motion(
    q1: float, q2: float, w1: float, w2: float, t1: float, t2: float
) -> None:
    arm = TwoLinkArm.true_plant()
    q, dq, tau = np.array([q1, q2]), np.array([w1, w2]), np.array([t1, t2])
    ddq = arm.forward_dynamics(q, dq, tau)
    M, h = arm.terms(q, dq)
    np.testing.assert_allclose(M @ ddq + h, tau, atol=1e-9)


def test_packed_parameters_layout() -> None:
    p = TwoLinkParams(gravity_form="physical")
    assert list(p.as_array()) == [4.0, 2.0, 1.0, 0.5, 0.2, 0.2, 9.81, 1.0]
    assert TwoLinkParams().as_array()[7] == 0.0
