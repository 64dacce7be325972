"""The realtime plant's guards at a step of its system clock, in this process (real rclpy, the
plant node's own methods, its system clock shifted in its module): what an answer to an
old-epoch stamp, still in flight when the step is seen, does to the held command
(RELIABILITY.md D16).

A step is no passage of time: the held command's stamp and the newest published stamp move
with the epoch. After a *backward* step an old-epoch answer then answers no published sample
and is refused; after a *forward* step it is older than the held command and loses to it. The
window this covers (the step seen, the next state not yet published) is under one period, too
short to aim at from another process (test/reliability/test_clock_step_hold.py covers the
held command across a real step under libfaketime).
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from types import SimpleNamespace

import numpy as np
import pytest
import rclpy
from rclpy.serialization import serialize_message

from tvsmc_ros.nodes import plant as plant_mod
from tvsmc_ros.nodes.messages import command
from tvsmc_ros.nodes.plant import PlantNode

TAU = np.array([1.5, -2.5])
"""[N m] the held command."""
LATE = np.array([9.0, 9.0])
"""[N m] the old-epoch answer in flight."""
STEP_NS = 300_000_000
"""[ns] the step of the system clock (whole periods)."""


@pytest.fixture(scope="module")
def realtime_context(_module_domain: None) -> Iterator[None]:
    rclpy.init(args=["--ros-args", "-p", "time_mode:=realtime", "-p", "use_sim_time:=false"])
    yield
    rclpy.try_shutdown()


@pytest.fixture
def node(realtime_context: None) -> Iterator[PlantNode]:
    n = PlantNode()  # not started: no loop thread; the test plays the loop's part
    try:
        yield n
    finally:
        n.destroy_node()


def _answer(node: PlantNode, t_ns: int, tau: np.ndarray) -> None:
    node._on_command(serialize_message(command(t_ns, tau)))


def _step_seen(node: PlantNode, monkeypatch, epoch: int, mono0: int, step_ns: int) -> int:
    """``_follow_clock_step`` with the plant's system clock ``step_ns`` off the monotonic one."""
    shifted = SimpleNamespace(
        time_ns=lambda: time.time_ns() + step_ns,
        monotonic_ns=time.monotonic_ns,
        monotonic=time.monotonic,
        sleep=time.sleep,
    )
    monkeypatch.setattr(plant_mod, "time", shifted)
    for _ in range(100):  # a pair of clock reads preempted (> 50 µs apart) concludes nothing
        moved = node._follow_clock_step(epoch, mono0)
        if moved != epoch:
            break
    monkeypatch.setattr(plant_mod, "time", time)
    return moved


@pytest.mark.parametrize("direction", [-1, 1], ids=["backward", "forward"])
def test_an_old_epoch_answer_in_flight_at_a_step_never_replaces_the_held_command(
    node: PlantNode, monkeypatch, direction: int
) -> None:
    h = node.period_ns
    mono0 = time.monotonic_ns()
    epoch = time.time_ns() // h * h  # the loop's stamps, read with mono0
    mono0 -= time.time_ns() - epoch
    for k in range(10):
        node._publish_realtime(epoch + k * h)
    last = epoch + 9 * h
    _answer(node, last, TAU)
    assert node._held is not None and node._held[0] == last and node.refused == 0
    moved = _step_seen(node, monkeypatch, epoch, mono0, direction * STEP_NS)
    delta = moved - epoch
    assert abs(delta - direction * STEP_NS) <= h, (delta, direction * STEP_NS)
    held_t, held_tau = node._held
    assert held_t == last + delta and np.array_equal(held_tau, TAU), "the command lost its age"
    assert node._published_ns == last + delta
    _answer(node, last, LATE)  # an answer to the old-epoch stamp, still in flight
    held_t, held_tau = node._held
    assert held_t == last + delta and np.array_equal(held_tau, TAU), (
        f"an old-epoch answer replaced the held command after a {direction:+d} step"
    )
    assert node.refused == (1 if direction < 0 else 0)  # backward: it answers no sample
    _answer(node, last + delta, LATE)  # an answer to the shifted stamp is taken
    assert np.array_equal(node._held[1], LATE)
