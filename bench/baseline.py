"""What the benchmarks compare against: a bare rclpy child process (no tvsmc_ros node code)."""

from __future__ import annotations

import signal

import rclpy
from rclpy.node import Node

from tvsmc_ros.nodes.common import make_executor


def spin_bare(node: Node) -> int:
    """Spin ``node`` on the nodes' executor with plain ``spin_once`` until SIGINT or SIGTERM,
    then clean up; the child's exit code (0). The baseline's loop, deliberately not
    ``run_node``. The signal only ends the loop: rclpy's own handler would shut the context
    down first, and a timer firing in between would log a failed publish."""
    stop: list[int] = []
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda signum, _frame: stop.append(signum))
    executor = make_executor()
    executor.add_node(node)
    try:
        while rclpy.ok() and not stop:
            executor.spin_once(timeout_sec=0.05)
    except (KeyboardInterrupt, rclpy.executors.ExternalShutdownException):
        pass
    executor.remove_node(node)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0
