"""tvsmc_ros: global time-varying sliding-mode control (Boukattaya et al., 2019) for ROS 2 Jazzy."""

__version__ = "0.1.0"
