"""The plant the plant node runs: RK4 under a zero-order-held, clipped torque."""

from __future__ import annotations

import math

import numpy as np
import pytest
from core.toymodels import DecoupledMasses, GenericTwoLink
from hypothesis import given, settings
from hypothesis import strategies as st

from tvsmc_ros.core.config import ConfigError
from tvsmc_ros.core.disturbance import Disturbance
from tvsmc_ros.core.integrators import rk4_two_link
from tvsmc_ros.core.models import TwoLinkArm
from tvsmc_ros.core.plant import Plant, check_state


def _paper_plant(model: TwoLinkArm | None = None, **kw: object) -> Plant:
    return Plant(
        model or TwoLinkArm.true_plant(),
        Disturbance(),
        step_ns=100_000,
        effort_limit=50.0,
        q0=(1.0, 1.5),
        dq0=(0.0, -2.0),
        **kw,
    )  # type: ignore[arg-type]


def test_advance_is_rk4_of_the_clipped_command() -> None:
    plant = _paper_plant()
    applied = plant.advance(5_000_000, 1_000_000, np.array([80.0, -10.0]))
    assert list(applied) == [50.0, -10.0]
    x = rk4_two_link(
        TwoLinkArm.true_plant().packed,
        1.0,
        np.array([1.0, 1.5, 0.0, -2.0]),
        5_000_000,
        100_000,
        10,
        50.0,
        -10.0,
    )
    q, dq = plant.state()
    assert np.array_equal(np.concatenate([q, dq]), x)


def test_generic_model_path_is_bit_identical_to_the_fast_path() -> None:
    fast, slow = _paper_plant(), _paper_plant(GenericTwoLink(TwoLinkArm.true_plant().params))
    assert fast._arm is not None and slow._arm is None
    rng = np.random.default_rng(1)
    for k in range(50):
        tau = rng.uniform(-60, 60, 2)
        a = fast.advance(k * 1_000_000, 1_000_000, tau)
        b = slow.advance(k * 1_000_000, 1_000_000, tau)
        assert np.array_equal(a, b)
    assert np.array_equal(fast.q, slow.q) and np.array_equal(fast.dq, slow.dq)


def test_zoh_and_successive_intervals_compose() -> None:
    # one 2 ms interval == two 1 ms intervals with the same command (time is absolute ns)
    a, b = _paper_plant(), _paper_plant()
    tau = np.array([10.0, 5.0])
    a.advance(0, 2_000_000, tau)
    b.advance(0, 1_000_000, tau)
    b.advance(1_000_000, 1_000_000, tau)
    assert np.array_equal(a.q, b.q) and np.array_equal(a.dq, b.dq)


def test_zero_duration_leaves_the_state() -> None:
    plant = _paper_plant()
    q0, dq0 = plant.state()
    plant.advance(0, 0, np.zeros(2))
    assert np.array_equal(plant.q, q0) and np.array_equal(plant.dq, dq0)


@pytest.mark.parametrize("tau", [[math.nan, 0.0], [0.0, math.inf], [1.0], [1.0, 2.0, 3.0]])
def test_refuses_bad_commands_without_integrating(tau: list[float]) -> None:
    plant = _paper_plant()
    q0, dq0 = plant.state()
    with pytest.raises(ValueError, match="finite values"):
        plant.advance(0, 1_000_000, np.array(tau))
    assert np.array_equal(plant.q, q0) and np.array_equal(plant.dq, dq0)


@pytest.mark.parametrize("duration", [150_000, -100_000, 1.0e6, True])
def test_refuses_intervals_that_are_not_whole_steps(duration: object) -> None:
    with pytest.raises(ValueError, match="whole number"):
        _paper_plant().advance(0, duration, np.zeros(2))  # type: ignore[arg-type]


def test_state_returns_copies_and_reset() -> None:
    plant = _paper_plant()
    q, dq = plant.state()
    q[0] = 99.0
    assert plant.q[0] == 1.0
    held = plant.q
    plant.advance(0, 1_000_000, np.zeros(2))
    assert held[0] == 1.0  # a reference taken before advance keeps its values
    plant.reset([0.1, 0.2], [0.3, 0.4])
    assert list(plant.q) == [0.1, 0.2] and list(plant.dq) == [0.3, 0.4]
    with pytest.raises(ConfigError):
        plant.reset([0.1], [0.3, 0.4])


def test_actuator_clip_and_list_commands() -> None:
    plant = _paper_plant()
    assert list(plant.actuator(np.array([-1e9, 49.0]))) == [-50.0, 49.0]
    assert list(plant.advance(0, 100_000, [1.0, 2.0])) == [1.0, 2.0]
    inf_plant = Plant(TwoLinkArm.true_plant())
    assert inf_plant.effort_limit == math.inf
    assert list(inf_plant.actuator(np.array([1e9, -1e9]))) == [1e9, -1e9]


def test_no_disturbance_by_default_and_generic_model() -> None:
    plant = Plant(DecoupledMasses((1.0, 2.0, 4.0), g0=0.0), q0=[0, 0, 0], dq0=[0, 0, 0])
    plant.advance(0, 1_000_000_000, np.array([1.0, 2.0, 4.0]))  # 1 s of unit acceleration
    np.testing.assert_allclose(plant.q, [0.5, 0.5, 0.5], rtol=1e-12)
    np.testing.assert_allclose(plant.dq, [1.0, 1.0, 1.0], rtol=1e-12)


def test_check_state() -> None:
    check_state(np.zeros(2), np.zeros(2))
    with pytest.raises(ConfigError, match=r"dq\[1\]"):
        check_state(np.zeros(2), np.array([0.0, math.nan]))


@settings(max_examples=100, deadline=None)
@given(st.floats(-1.7e308, 1.7e308), st.floats(-1.7e308, 1.7e308), st.floats(1e-3, 1e4))
def test_applied_torque_never_exceeds_the_effort_limit(t1: float, t2: float, limit: float) -> None:
    plant = Plant(TwoLinkArm.true_plant(), step_ns=1_000_000, effort_limit=limit)
    applied = plant.advance(0, 1_000_000, np.array([t1, t2]))
    assert np.all(np.abs(applied) <= limit)
    assert np.all(applied == np.clip([t1, t2], -limit, limit))
