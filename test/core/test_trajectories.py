"""Reference profiles: eq 75 at t = 0, and every derivative against finite differences."""

from __future__ import annotations

import numpy as np
import pytest

from tvsmc_ros.core.config import ConfigError
from tvsmc_ros.core.controllers.tvsmc import TVSMCConfig
from tvsmc_ros.core.sliding_surface import forcing_coefficient
from tvsmc_ros.core.trajectories import (
    PROFILES,
    HoldReference,
    PaperReference,
    PointToPointReference,
    Reference,
    SinusoidReference,
    check_finite_time,
    make_reference,
)

Q0, DQ0 = np.array([1.0, 1.5]), np.array([0.0, -2.0])


def test_eq75_initial_errors_and_coefficient() -> None:
    qd, dqd, _ = PaperReference().sample(0.0)
    e1, e2 = Q0 - qd, DQ0 - dqd
    np.testing.assert_allclose(e1, [0.8, -1.0], atol=1e-15)
    np.testing.assert_allclose(e2, [0.0, 0.0], atol=1e-15)
    cfg = TVSMCConfig()  # n = 5, tf = 1
    A = [forcing_coefficient(e1[i], e2[i], cfg.n, cfg.tf, cfg.delta) for i in range(2)]
    np.testing.assert_allclose(A, [4.0, -5.0], atol=1e-14)


def test_eq75_values() -> None:
    qd, _, _ = PaperReference().sample(2.0)
    a, b = np.exp(-2.0), np.exp(-8.0)
    np.testing.assert_allclose(qd, [1.25 - 1.4 * a + 0.35 * b, 1.25 + a + 0.25 * b], rtol=1e-15)
    qd_inf, dqd_inf, ddqd_inf = PaperReference().sample(60.0)
    np.testing.assert_allclose(qd_inf, [1.25, 1.25], atol=1e-20)
    assert np.abs(dqd_inf).max() < 1e-20 and np.abs(ddqd_inf).max() < 1e-20


PROFILE_CASES: list[Reference] = [
    PaperReference(),
    HoldReference((0.3, -0.2, 1.0)),
    SinusoidReference(),
    SinusoidReference(offset=(0.1,), amplitude=(2.0,), frequency=(1.3,), phase=(0.4,)),
    PointToPointReference(),
    PointToPointReference(start=(0.0, 0.0, 1.0), goal=(1.0, -1.0, 0.0), t_start=0.5, duration=1.5),
]


@pytest.mark.parametrize("ref", PROFILE_CASES, ids=lambda r: type(r).__name__)
def test_derivatives_match_finite_differences(ref: Reference) -> None:
    h = 1e-5
    for t in np.linspace(0.013, 3.9, 23):
        q, dq, ddq = ref.sample(float(t))
        qp, dqp, _ = ref.sample(float(t) + h)
        qm, dqm, _ = ref.sample(float(t) - h)
        assert q.shape == dq.shape == ddq.shape == (ref.n_joints,)
        np.testing.assert_allclose(dq, (qp - qm) / (2 * h), rtol=1e-6, atol=1e-7)
        np.testing.assert_allclose(ddq, (dqp - dqm) / (2 * h), rtol=1e-6, atol=1e-6)


def test_point_to_point_ends_at_rest() -> None:
    ref = PointToPointReference(start=(1.0, 1.5), goal=(0.5, 2.0), t_start=0.5, duration=2.0)
    for t in (0.0, 0.5):
        q, dq, ddq = ref.sample(t)
        assert list(q) == [1.0, 1.5] and not dq.any() and not ddq.any()
    for t in (2.5, 10.0):
        q, dq, ddq = ref.sample(t)
        np.testing.assert_allclose(q, [0.5, 2.0], rtol=1e-15)
        assert not dq.any() and not ddq.any()
    q, _, _ = ref.sample(1.5)
    np.testing.assert_allclose(q, [0.75, 1.75], rtol=1e-15)  # midpoint of the quintic


def test_make_reference_by_name() -> None:
    assert PROFILES == ("paper", "hold", "sinusoid", "point_to_point")
    assert isinstance(make_reference("paper"), PaperReference)
    hold = make_reference("hold", q=(1.0, 2.0))
    assert isinstance(hold, HoldReference) and hold.n_joints == 2
    assert isinstance(make_reference("sinusoid"), SinusoidReference)
    p2p = make_reference("point_to_point", goal=(0.0, 0.0), duration=1.0)
    assert isinstance(p2p, PointToPointReference)


def test_hold_returns_fresh_arrays() -> None:
    ref = HoldReference((1.0, 2.0))
    q, dq, ddq = ref.sample(0.0)
    q[0] = 5.0
    dq[0] = 1.0
    assert ref.sample(0.0)[0][0] == 1.0 and ddq[0] == 0.0 and ref.sample(0.0)[2][0] == 0.0


def test_check_finite_time() -> None:
    assert check_finite_time(1) == 1.0
    with pytest.raises(ConfigError, match="t="):
        check_finite_time(float("nan"))
