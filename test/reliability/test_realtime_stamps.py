"""Stamps to a realtime controller alone (a test-side plant and trajectory).

Its own module: the other modules' module-scoped graphs (a realtime plant publishing
/joint_states, a lockstep controller answering them) would otherwise share the topics.
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from tvsmc_ros.graph import realtime_overrides, write_params

from .probes import H_NS, Injector, joint_state_msg, reference_msg, start_node, stop_proc

NAMES = ["joint1", "joint2"]


@pytest.fixture(scope="module")
def rt_controller(rclpy_ctx, ros_env, tmp_path_factory) -> Iterator[tuple[Injector, Path]]:
    """A realtime controller alone; the test is its plant (states stamped with the system
    clock) and its trajectory node (one long window holding q = 1.25 rad)."""
    tmp = tmp_path_factory.mktemp("rt_controller")
    # generous timeouts: what is tested is the stamp logic, not this machine's latency; the
    # tests publish their next state well within state_timeout (else the controller's steady
    # watchdog reports the outage, one more in rejected_inputs)
    ov = realtime_overrides(controller={"state_timeout": 1.0, "reference_timeout": 60.0})
    params = write_params(tmp / "params.yaml", {"controller": ov["controller"]})
    inj = Injector("rt_controller_probe", states=False)
    proc = start_node("controller", params, ros_env, tmp / "logs")
    log = tmp / "logs" / "controller.log"
    try:
        assert inj.spin_until(lambda: inj.controller_ready(log), 60.0), log.read_text(
            errors="replace"
        )
        inj.spin_for(0.5)
        k0 = time.time_ns() // H_NS - 100
        points = 30_000  # 30 s of grid points
        q = np.full((points, 2), 1.25)
        z = np.zeros((points, 2))
        inj.ref_pub.publish(reference_msg(k0 * H_NS, NAMES, q, z, z))
        inj.spin_for(0.5)
        yield inj, log
    finally:
        code = stop_proc(proc)
        inj.close()
    assert code == 0, log.read_text(errors="replace")[-2500:]


def _rt_state(inj: Injector, t_ns: int) -> None:
    inj.js_pub.publish(joint_state_msg(t_ns, NAMES, [1.2, 1.3], [0.0, 0.0], [0.0, 0.0]))


def _rt_answer(inj: Injector, log: Path) -> dict[str, np.ndarray]:
    """Publish a state stamped now (on the grid); its command and diagnostics must come."""
    t_ns = time.time_ns() // H_NS * H_NS
    _rt_state(inj, t_ns)
    assert inj.spin_until(
        lambda: inj.seen.command_at(t_ns) is not None and inj.seen.diag_at(t_ns) is not None,
        10.0,
    ), f"no answer to a fresh state\n{log.read_text(errors='replace')[-2500:]}"
    diag = inj.seen.diag_at(t_ns)
    assert diag is not None
    return diag


def test_rt_future_stamped_state_is_refused_and_blocks_nothing(rt_controller) -> None:
    """A state stamped 1000 s ahead is refused; it must not become the 'last answered' stamp
    that every later (correct) state would be older than."""
    inj, log = rt_controller
    before = _rt_answer(inj, log)["rejected_inputs"][0]
    t_future = (time.time_ns() // H_NS + 1_000_000) * H_NS
    _rt_state(inj, t_future)
    inj.spin_for(0.3)
    assert inj.seen.command_at(t_future) is None, "answered a state stamped 1000 s ahead"
    after = _rt_answer(inj, log)  # and the next correct state is answered
    assert after["rejected_inputs"][0] == before + 1
    assert "in the future" in log.read_text(errors="replace")
