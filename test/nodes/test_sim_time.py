"""Sim time in lockstep, in this process (real rclpy, no DDS peer needed): the plant sets its own
node clock from the time it publishes, the controller from the stamps of the states it receives
(neither reads /clock), the trajectory node follows its node clock without a /clock
subscription of its own, and ``use_sim_time`` cannot change at runtime."""

from __future__ import annotations

from collections.abc import Iterator

import pytest
import rclpy
from rclpy.clock import ClockType
from rclpy.parameter import Parameter
from rclpy.time import Time

from tvsmc_ros.nodes.controller import ControllerNode
from tvsmc_ros.nodes.plant import PlantNode
from tvsmc_ros.nodes.trajectory import TrajectoryNode

H_NS = 1_000_000


@pytest.fixture(scope="module")
def sim_time_context(_module_domain: None) -> Iterator[None]:
    """rclpy initialised with ``use_sim_time:=true`` for every node of this module; and
    ``lockstep_nice:=0``: a lockstep trajectory node renices its whole process, here the test
    session's own."""
    rclpy.init(args=["--ros-args", "-p", "use_sim_time:=true", "-p", "lockstep_nice:=0"])
    yield
    rclpy.try_shutdown()


def _clock_subscriptions(node: rclpy.node.Node) -> int:
    return sum(1 for sub in node.subscriptions if sub.topic_name == "/clock")


def test_plant_sets_its_own_clock_without_subscribing_clock(sim_time_context: None) -> None:
    node = PlantNode()
    try:
        assert node.get_clock().ros_time_is_active
        assert _clock_subscriptions(node) == 0, "the plant reads its own /clock back"
        assert node.get_clock().now().nanoseconds == 0
        node._publish_sample(7 * H_NS)  # what a lockstep step publishes
        assert node.get_clock().now().nanoseconds == 7 * H_NS
        node._publish_sample(3 * H_NS)  # a restart may take time back: the clock follows
        assert node.get_clock().now().nanoseconds == 3 * H_NS
    finally:
        node.destroy_node()


def test_controller_clock_follows_the_states_it_receives(sim_time_context: None) -> None:
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState

    node = ControllerNode()
    try:
        assert node.get_clock().ros_time_is_active
        assert _clock_subscriptions(node) == 0, "the controller reads /clock for the stamps"
        assert node.get_clock().now().nanoseconds == 0
        for t_ns in (7 * H_NS, 8 * H_NS, 3 * H_NS):  # 3 ms: a restarted plant takes time back
            js = JointState(name=["joint1", "joint2"], position=[1.0, 1.5], velocity=[0.0, 0.0])
            js.header.stamp.sec, js.header.stamp.nanosec = t_ns // 10**9, t_ns % 10**9
            node._on_state(serialize_message(js))  # what the state subscription delivers
            assert node.get_clock().now().nanoseconds == t_ns
    finally:
        node.destroy_node()


@pytest.mark.parametrize("node_cls", [PlantNode, TrajectoryNode, ControllerNode])
def test_use_sim_time_is_fixed_at_runtime(sim_time_context: None, node_cls: type) -> None:
    node = node_cls()
    try:
        (result,) = node.set_parameters([Parameter("use_sim_time", value=False)])
        assert not result.successful
        assert "use_sim_time" in result.reason and "fixed at startup" in result.reason
        assert node.get_parameter("use_sim_time").value is True
        assert node.get_clock().ros_time_is_active, "the refused change switched the clock"
        (same,) = node.set_parameters([Parameter("use_sim_time", value=True)])
        assert same.successful, same.reason  # setting the value it has is no change
    finally:
        node.destroy_node()


def test_trajectory_follows_its_node_clock(sim_time_context: None) -> None:
    import os

    before = os.getpriority(os.PRIO_PROCESS, 0)
    node = TrajectoryNode()
    assert os.getpriority(os.PRIO_PROCESS, 0) == before, "the test session was reniced"
    try:
        # one /clock subscription: the node clock's (rclpy TimeSource), none of its own
        assert _clock_subscriptions(node) == 1
        assert (node.published, node.window_k0) == (1, 0)
        clock = node.get_clock()

        def set_time(t_ns: int) -> None:
            clock.set_ros_time_override(Time(nanoseconds=t_ns, clock_type=ClockType.ROS_TIME))

        set_time(50 * H_NS)  # before the middle of the 200-point window: nothing due
        assert (node.published, node.window_k0) == (1, 0)
        set_time(100 * H_NS)
        assert (node.published, node.window_k0) == (2, 100)
        set_time(3 * H_NS)  # time went back (restarted plant): a window from there
        assert (node.published, node.window_k0) == (3, 3)
    finally:
        node.destroy_node()
