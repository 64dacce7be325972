"""What the benchmarks compare against: a bare rclpy child process (no tvsmc_ros node code)."""

from __future__ import annotations

import rclpy
from rclpy.node import Node

from tvsmc_ros.nodes.common import make_executor


def spin_bare(node: Node) -> int:
    """Spin ``node`` on the nodes' executor with plain ``spin_once`` until SIGINT, then clean
    up; the child's exit code (0). The baseline's loop, deliberately not ``run_node``."""
    executor = make_executor()
    executor.add_node(node)
    try:
        while rclpy.ok():
            executor.spin_once(timeout_sec=0.05)
    except (KeyboardInterrupt, rclpy.executors.ExternalShutdownException):
        pass
    node.destroy_node()
    rclpy.try_shutdown()
    return 0
