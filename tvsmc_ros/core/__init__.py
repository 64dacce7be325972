"""Pure control core: models, controllers, saturation, integrators, metrics.

Nothing in this package imports rclpy (``test/core/test_purity.py`` checks it), so the same
numbers come out of an offline simulation and out of the ROS graph, which wraps these objects.
"""
