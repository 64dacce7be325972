"""The plant node alone in its process; the test side plays the controller over real DDS."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from tvsmc_ros.core.simulation import paper_scenario
from tvsmc_ros.nodes.common import STREAM_QOS
from tvsmc_ros.nodes.messages import command

from .ros_probe import Probe, logs, start_graph

H_NS = 1_000_000


@pytest.fixture
def plant(rclpy_context, ros_env, tmp_path):
    overrides = {"plant": {"duration": 0.003, "resend_timeout": 0.3}}
    g = start_graph(tmp_path, ros_env, overrides, nodes=("plant",))
    probe = Probe("test_probe_plant")
    yield g, probe
    g.stop()
    probe.close()


def test_lockstep_protocol(plant):
    g, probe = plant
    arrivals: list[int] = []
    probe.node.create_subscription(  # every arrival, duplicates included
        JointState,
        "/joint_states",
        lambda m: arrivals.append(m.header.stamp.sec * 10**9 + m.header.stamp.nanosec),
        STREAM_QOS,
    )
    # 1. Our state subscription alone is not a controller: the plant publishes nothing.
    probe.spin_until(lambda: False, timeout=1.5)
    assert arrivals == [], "plant published before the controller's endpoints matched"
    pub = probe.node.create_publisher(Float64MultiArray, "/effort_controller/commands", STREAM_QOS)
    assert probe.spin_until(lambda: 0 in probe.data.states, timeout=20.0), logs(g)
    q0, dq0, effort0 = probe.data.states[0]
    assert q0.tolist() == [1.0, 1.5] and dq0.tolist() == [0.0, -2.0]
    assert effort0.tolist() == [0.0, 0.0]
    # 2. An answer to another stamp is ignored; the sample is re-sent after resend_timeout.
    pub.publish(command(5 * H_NS, np.array([1.0, 1.0])))
    assert probe.spin_until(lambda: arrivals.count(0) >= 2, timeout=3.0), arrivals
    assert H_NS not in probe.data.states
    # 3. Malformed commands are refused and never applied.
    bad_nan = command(0, np.array([math.nan, 1.0]))
    bad_inf = command(0, np.array([1.0, math.inf]))
    bad_len = command(0, np.array([1.0, 2.0, 3.0]))
    no_label = Float64MultiArray(data=[1.0, 2.0])
    no_label.layout.dim = [MultiArrayDimension(label="joint", size=2, stride=2)]
    for msg in (bad_nan, bad_inf, bad_len, no_label):
        pub.publish(msg)
    probe.spin_until(lambda: False, timeout=0.5)
    assert H_NS not in probe.data.states, "a malformed command was applied"
    # 4. The matching command is applied over [0, h): the next sample carries the clip.
    pub.publish(command(0, np.array([80.0, -3.0])))
    assert probe.spin_until(lambda: H_NS in probe.data.states, timeout=5.0), logs(g)
    q1, dq1, effort1 = probe.data.states[H_NS]
    assert effort1.tolist() == [50.0, -3.0]
    ref = paper_scenario().make_plant()
    ref.advance(0, H_NS, np.array([80.0, -3.0]))
    assert np.array_equal(q1, ref.q) and np.array_equal(dq1, ref.dq)
    # 5. Duration 3 ms: after three applied steps the final state t_3 and exit 0.
    for k in (1, 2):
        pub.publish(command(k * H_NS, np.array([0.0, 0.0])))
        assert probe.spin_until(lambda k=k: (k + 1) * H_NS in probe.data.states, 5.0), logs(g)
    assert g.wait("plant", timeout=10.0) == 0, logs(g)
    log = g.log("plant")
    assert "command refused" in log and "done after 3 steps" in log, log


def test_sigint_exits_zero(plant):
    g, probe = plant
    end = time.monotonic() + 30.0
    while "waiting for the controller" not in g.log("plant") and time.monotonic() < end:
        time.sleep(0.05)  # SIGINT once the node is up (not while Python imports numba)
    codes = g.stop()
    assert codes == {"plant": 0}, logs(g)


def test_bad_parameter_is_refused_at_startup(rclpy_context, ros_env, tmp_path):
    g = start_graph(tmp_path, ros_env, {"plant": {"integration_step": 0.0003}}, nodes=("plant",))
    code = g.wait("plant", timeout=20.0)
    g.stop()
    assert code == 2 and "must divide control_period" in g.log("plant"), g.log("plant")


def test_wait_for_start_holds_step_zero_until_the_start_service(rclpy_context, ros_env, tmp_path):
    from std_srvs.srv import Trigger

    g = start_graph(tmp_path, ros_env, {"plant": {"wait_for_start": True}}, nodes=("plant",))
    probe = Probe("test_probe_start")
    try:
        probe.node.create_publisher(Float64MultiArray, "/effort_controller/commands", STREAM_QOS)
        probe.spin_until(lambda: "waiting for the controller" in g.log("plant"), timeout=30.0)
        probe.spin_until(lambda: False, timeout=1.0)
        assert probe.data.states == {}, "step 0 before the start call"
        resp = probe.call(Trigger, "/plant/start", Trigger.Request())
        assert resp.success, resp.message
        assert probe.spin_until(lambda: 0 in probe.data.states, timeout=10.0), logs(g)
    finally:
        codes = g.stop()
        probe.close()
    assert codes == {"plant": 0}, logs(g)


def test_realtime_holds_a_command_then_zeroes_it_when_stale(rclpy_context, ros_env, tmp_path):
    from tvsmc_ros.graph import realtime_overrides

    overrides = realtime_overrides(plant={"command_timeout": 0.3, "duration": 0.0})
    g = start_graph(tmp_path, ros_env, {"plant": overrides["plant"]}, nodes=("plant",))
    probe = Probe("test_probe_rt_plant")
    try:
        pub = probe.node.create_publisher(
            Float64MultiArray, "/effort_controller/commands", STREAM_QOS
        )
        assert probe.spin_until(lambda: len(probe.data.states) > 20, timeout=30.0), logs(g)
        stamps = sorted(probe.data.states)
        assert all(b - a >= H_NS for a, b in zip(stamps, stamps[1:], strict=False))
        assert all(t % H_NS == 0 for t in stamps)
        pub.publish(command(stamps[-1], np.array([math.nan, 0.0])))  # refused, never held
        probe.spin_until(lambda: False, timeout=0.3)  # depth-1 input: one message at a time
        latest = max(probe.data.states)
        pub.publish(command(latest, np.array([5.0, -5.0])))
        held = lambda: any(  # noqa: E731
            np.array_equal(e, [5.0, -5.0]) for t, (_, _, e) in probe.data.states.items()
        )
        assert probe.spin_until(held, timeout=5.0), "the command was never applied"
        t_applied = min(
            t for t, (_, _, e) in probe.data.states.items() if np.array_equal(e, [5.0, -5.0])
        )
        # No more commands: 300 ms after the command's stamp the torque is zero again.
        probe.spin_until(lambda: max(probe.data.states) > t_applied + 500 * H_NS, timeout=5.0)
        late = [e for t, (_, _, e) in probe.data.states.items() if t > latest + 310 * H_NS]
        assert late and all(np.array_equal(e, [0.0, 0.0]) for e in late)
    finally:
        codes = g.stop()
        probe.close()
    assert codes == {"plant": 0}, logs(g)
    assert "command refused" in g.log("plant")
