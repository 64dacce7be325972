"""``trajectory`` node: reference preview windows on ``/reference`` (JointTrajectory).

Each window holds ``preview_points`` points on the control grid k h: header.stamp = time of
points[0], points[i].time_from_start = i h, positions/velocities/accelerations = q_d, q̇_d, q̈_d
from :func:`tvsmc_ros.core.trajectories.make_reference`. QoS reliable + transient_local with a
history of 100 windows (``REFERENCE_PUB_QOS``): a late joiner with a depth-1 subscription gets
the current window, and a reader that stalls still gets every window (D20).

lockstep
    The reference time is the plant's time (epoch 0), so points are ``sample(k h)`` exactly as
    the offline simulator evaluates them. The first window (k = 0) is published at start; on
    ``/clock`` the next window, starting at the clock's grid point, is published when the clock
    passes the middle of the current one (or jumps backwards, e.g. a restarted plant). With
    ``use_sim_time`` (the default) the node acts on its sim-time clock's updates (a jump
    callback), without a /clock subscription of its own; without it, it subscribes /clock.
    ``use_sim_time`` is fixed at startup.
realtime
    The reference starts at the node's start (epoch = the next multiple of h of ROS time); a
    timer on the node clock publishes the next window when the clock passes the middle of the
    current one; a new window starts two periods before "now" so a state in flight still finds
    its grid point.

Profile options are parameters ``<profile>.<option>`` (e.g. ``sinusoid.amplitude``); all are
read-only at runtime.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from typing import Any

import numpy as np
from rclpy.clock import Clock as RosClock
from rclpy.clock import ClockType, JumpThreshold, TimeJump
from rclpy.duration import Duration
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from trajectory_msgs.msg import JointTrajectory

from tvsmc_ros.core.config import ConfigError, integer_in, one_of, positive, ros_names
from tvsmc_ros.core.timebase import to_ns
from tvsmc_ros.core.trajectories import PROFILES, make_reference
from tvsmc_ros.nodes.common import CLOCK_QOS, REFERENCE_PUB_QOS, time_to_ns
from tvsmc_ros.nodes.messages import reference_bytes
from tvsmc_ros.nodes.params import declare, declare_time_mode
from tvsmc_ros.nodes.process import run_node
from tvsmc_ros.nodes.realtime import process_nice

#: Options of each profile: name -> (default, description); parameters ``<profile>.<name>``.
PROFILE_OPTIONS: dict[str, dict[str, tuple[Any, str]]] = {
    "paper": {},
    "hold": {"q": ([1.25, 1.25], "held position [rad]")},
    "sinusoid": {
        "offset": ([1.0, 1.0], "offset [rad]"),
        "amplitude": ([0.5, 0.5], "amplitude [rad]"),
        "frequency": ([0.25, 0.25], "frequency [Hz]"),
        "phase": ([0.0, 0.0], "phase [rad]"),
    },
    "point_to_point": {
        "start": ([1.0, 1.5], "start position [rad]"),
        "goal": ([0.5, 2.0], "goal position [rad]"),
        "t_start": (0.0, "start of the move [s]"),
        "duration": (2.0, "length of the move [s]"),
    },
}


LOCKSTEP_NICE_DEFAULT = 10
"""Default ``lockstep_nice``. In lockstep the plant and the controller take turns on the loop's
critical path while this node wakes at every /clock sample (about 145 µs of CPU a step here):
niced, it yields the CPU to them on a loaded machine. ``bench_lockstep.py``, 5 interleaved
pairs (session 14): 2656-2754 against 2424-2661 steps/s, faster in 4 (one tie), every round
>= 70 % of its ping-pong against 3 of 5. A window is still published 100 steps before it is
needed; a late one makes the controller wait, never lose a sample (ARCHITECTURE.md). It renices
the whole process: where the node shares its process with others (a composed container, an
in-process test), set 0."""


class TrajectoryNode(Node):
    """Publishes preview windows of the configured reference profile."""

    def __init__(self) -> None:
        super().__init__("trajectory")
        self.profile = str(declare(self, "profile", "paper", f"one of {', '.join(PROFILES)}"))
        one_of("profile", self.profile, PROFILES)
        options: dict[str, dict[str, Any]] = {}
        for prof, opts in PROFILE_OPTIONS.items():
            options[prof] = {
                name: declare(self, f"{prof}.{name}", default, desc)
                for name, (default, desc) in opts.items()
            }
        self.reference = make_reference(self.profile, **options[self.profile])
        self.period_ns = to_ns(
            positive(
                "control_period", declare(self, "control_period", 1e-3, "control period h [s]")
            )
        )
        self.points = int(declare(self, "preview_points", 200, "points per window [-]"))
        if self.points < 2:
            raise ConfigError("preview_points", self.points, "must be >= 2")
        self.joint_names = [
            str(v)
            for v in declare(self, "joint_names", ["joint1", "joint2"], "joint names, in order")
        ]
        if len(self.joint_names) != self.reference.n_joints:
            raise ConfigError(
                "joint_names",
                self.joint_names,
                f"must name the profile's {self.reference.n_joints} joints",
            )
        ros_names("joint_names", self.joint_names)
        self.time_mode = declare_time_mode(self)
        self.published = 0
        self._pub = self.create_publisher(JointTrajectory, "/reference", REFERENCE_PUB_QOS)
        self.window_k0 = 0
        nice = integer_in(
            "lockstep_nice",
            declare(
                self,
                "lockstep_nice",
                LOCKSTEP_NICE_DEFAULT,
                "lockstep: niceness added to every thread of this process, 0-19 (its windows "
                "go out 100 steps ahead of need: off the loop's critical path); 0 leaves it",
            ),
            0,
            19,
        )
        if self.time_mode == "lockstep":
            if nice:
                failed, threads = process_nice(nice)
                if failed is not None:
                    self.get_logger().warning(f"process: {failed}")
                else:
                    self.get_logger().info(f"process: niceness +{nice} for its {threads} threads")
            self.epoch_ns = 0
            if self.get_parameter("use_sim_time").value:
                # The node clock already follows /clock (rclpy's TimeSource): act on its
                # updates instead of a second /clock subscription. Every reader of /clock
                # costs the plant's publish and this process a delivery per step (one run
                # here: 62 vs 23 us CPU per /clock sample; ARCHITECTURE.md "Time modes").
                # (the handle is kept: the callback lives only as long as it)
                self._jump = self.get_clock().create_jump_callback(
                    JumpThreshold(
                        min_forward=Duration(nanoseconds=1),
                        min_backward=Duration(nanoseconds=-1),
                        on_clock_change=False,
                    ),
                    post_callback=self._on_time_jump,
                )
            else:  # a lockstep node on the system clock: follow /clock itself
                self.create_subscription(Clock, "/clock", self._on_clock, CLOCK_QOS)
            self.publish_window(0)
        else:
            now = self.get_clock().now().nanoseconds
            self.epoch_ns = -(-now // self.period_ns) * self.period_ns
            self.publish_window(self.epoch_ns // self.period_ns)
            check = max(self.points * self.period_ns / 1e9 / 10.0, 1e-3)
            # a steady timer: one on the system clock would not fire for as long as a
            # backward step of that clock lasts (the check itself reads the system clock)
            self.create_timer(
                check, self._on_timer, clock=RosClock(clock_type=ClockType.STEADY_TIME)
            )
        self.get_logger().info(
            f"profile {self.profile}: {self.points} points every {self.period_ns} ns, "
            f"{self.time_mode}"
        )

    def publish_window(self, k0: int) -> None:
        """Publish the window whose first point is grid sample ``k0``."""
        h = self.period_ns
        n = self.reference.n_joints
        q = np.empty((self.points, n))
        dq = np.empty((self.points, n))
        ddq = np.empty((self.points, n))
        for i in range(self.points):
            t_ns = (k0 + i) * h
            q[i], dq[i], ddq[i] = self.reference.sample((t_ns - self.epoch_ns) / 1e9)
        self._pub.publish(reference_bytes(k0 * h, h, self.joint_names, q, dq, ddq))
        self.window_k0 = k0
        self.published += 1

    def _due(self, t_ns: int) -> bool:
        start = self.window_k0 * self.period_ns
        return t_ns < start or t_ns >= start + (self.points // 2) * self.period_ns

    def _on_clock(self, msg: Clock) -> None:
        self._follow(time_to_ns(msg.clock))

    def _on_time_jump(self, _jump: TimeJump) -> None:
        """The sim-time node clock moved (a /clock sample, forwards or back)."""
        self._follow(self.get_clock().now().nanoseconds)

    def _follow(self, t_ns: int) -> None:
        """Lockstep: publish the window starting at ``t_ns`` [ns] when it is due."""
        if self._due(t_ns):
            self.publish_window(t_ns // self.period_ns)

    def _on_timer(self) -> None:
        t_ns = self.get_clock().now().nanoseconds
        if self._due(t_ns):
            k0 = max(t_ns // self.period_ns - 2, self.epoch_ns // self.period_ns)
            self.publish_window(k0)


def main(args: Sequence[str] | None = None) -> int:
    """Entry point of the ``trajectory`` executable (exit codes: :mod:`..process`)."""
    return run_node("trajectory", TrajectoryNode, args)


if __name__ == "__main__":
    sys.exit(main())
