"""Helpers shared by the node executables: stamps, QoS profiles and the executor.

The process life (spin loop, stop signals, exit codes) is :mod:`tvsmc_ros.nodes.process`.

Stamp labels (``stamp=<sec>.<nanosec>``) are the ROS-free helpers of
:mod:`tvsmc_ros.core.timebase`, re-exported here with the ``builtin_interfaces/Time``
conversions. All times are integer nanoseconds [ns] on the wire and inside the nodes.
"""

from __future__ import annotations

from typing import cast

import rclpy
from builtin_interfaces.msg import Time
from rclpy.clock import ClockType, ROSClock
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.time import Time as RosTime

from tvsmc_ros.core.timebase import format_stamp_label, join_ns, parse_stamp_label, split_ns

__all__ = [
    "CLOCK_PUB_QOS",
    "CLOCK_QOS",
    "LATEST_QOS",
    "REFERENCE_PUB_QOS",
    "REFERENCE_QOS",
    "STREAM_PUB_QOS",
    "STREAM_QOS",
    "format_stamp_label",
    "make_executor",
    "ns_to_time",
    "parse_stamp_label",
    "time_to_ns",
]

#: /reference: a late joiner gets the current preview window (ARCHITECTURE.md).
REFERENCE_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)

#: /reference publisher: as REFERENCE_QOS, with a history of 100 windows. With depth 1 a reader
#: that stalls while two windows go out never gets the first (a reliable KEEP_LAST writer
#: replaces an unacknowledged sample): a lockstep bag recorded under heavy CPU steal held 97 of
#: 100 windows, one hole of 102 steps uncovered (D20). 100 windows are 10 s of a 1 kHz run,
#: 3 s of the fastest lockstep here, about 1.2 MB. A late joiner with a depth-1 subscription (the
#: controller) still keeps only the newest.
REFERENCE_PUB_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=100,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)

#: /clock subscriptions: best effort, depth 1, like rclcpp::ClockQoS and rclpy's TimeSource
#: (only the newest time matters to a node clock).
CLOCK_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.BEST_EFFORT,
    durability=DurabilityPolicy.VOLATILE,
)

#: /joint_states, commands, diagnostics (subscriptions): reliable, volatile (a node that joins
#: late must not work through old samples); a deep history so that a slower reader (recorder,
#: test probe) loses nothing while it catches up (about 1 s at 1 kHz).
STREAM_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1000,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)

#: The same streams' publishers: transient local, so that a transient-local reader that
#: matches a writer late (the recorder, which requests transient local when every publisher
#: offers it, as rosbag2 does) still gets the writer's last ``depth`` samples: a recorded
#: lockstep run lost the first ~50 samples of /joint_states, commands and diagnostics when
#: the plant started before those writers had matched the recorder's readers (D17). Volatile
#: readers match it and get no history.
STREAM_PUB_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1000,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)

#: The lockstep plant's /clock publisher: the stream publishers' profile (reliable, transient
#: local, 1000 deep), so that a reliable reader (the recorder, ``ros2 bag record``) gets every
#: sample; best-effort readers (node clocks, CLOCK_QOS) match it too and cost it nothing extra.
#: A best-effort /clock lost 0.1-1.8 % of its samples in 3 of 5 recorded 10 s runs on 2 cores;
#: the reliable one costs such a run about 8 % of its steps/s (RELIABILITY.md, D14).
CLOCK_PUB_QOS = STREAM_PUB_QOS

#: Realtime inputs (controller's /joint_states, plant's commands): only the newest sample
#: matters, so a backlog after a stall is dropped by the middleware instead of being worked off.
LATEST_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)


def time_to_ns(stamp: Time) -> int:
    """Integer nanoseconds [ns] of a ``builtin_interfaces/Time``."""
    return join_ns(int(stamp.sec), int(stamp.nanosec))


def ns_to_time(t_ns: int) -> Time:
    """A ``builtin_interfaces/Time`` holding ``t_ns`` [ns] (non-negative)."""
    sec, nsec = split_ns(t_ns)
    return Time(sec=sec, nanosec=nsec)


def own_sim_clock(node: Node) -> bool:
    """Make a lockstep node's sim-time clock its own to set (:func:`set_sim_time`): rclpy's
    TimeSource stops reading /clock for it. Returns whether it did (the node uses sim time).

    For the nodes that see every step's time in the loop's own messages (the plant publishes
    it, the controller receives it as the state's stamp): each /clock sample cost them one
    delivery and one callback per step, for the time they already had (ARCHITECTURE.md, Time
    modes). The clock then shows what /clock would show, when the step happens; ``use_sim_time``
    itself is fixed at startup (:func:`tvsmc_ros.nodes.params.declare_time_mode`).
    """
    if not bool(node.get_parameter("use_sim_time").value):
        return False
    node._time_source.detach_node()  # drops the /clock subscription, keeps ROS time on
    set_sim_time(node, 0)
    return True


def set_sim_time(node: Node, t_ns: int) -> None:
    """Set the sim-time clock of a node that owns it (:func:`own_sim_clock`) to ``t_ns`` [ns]."""
    clock = cast(ROSClock, node.get_clock())  # a Node's clock is always a ROSClock
    clock.set_ros_time_override(RosTime(nanoseconds=t_ns, clock_type=ClockType.ROS_TIME))


def make_executor() -> rclpy.executors.Executor:
    """The executor every node spins: ``EventsExecutor`` (about 3x the round trips/s of the
    ``SingleThreadedExecutor`` here); drive it with :func:`tvsmc_ros.nodes.process.spin_loop`,
    never bare ``spin()``."""
    from rclpy.experimental import EventsExecutor

    return EventsExecutor()
