"""Start plant, trajectory and controller with config/params.yaml (lockstep by default)."""

from __future__ import annotations

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch_ros.actions import Node


def generate_launch_description() -> LaunchDescription:
    """The three nodes of the graph, each with the shared parameters file."""
    params = os.path.join(get_package_share_directory("tvsmc_ros"), "config", "params.yaml")
    return LaunchDescription(
        [
            Node(package="tvsmc_ros", executable=name, name=name, parameters=[params],
                 output="screen")
            for name in ("plant", "trajectory", "controller")
        ]
    )
