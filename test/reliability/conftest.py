"""rclpy in the test process for the reliability modules that probe real node processes."""

from __future__ import annotations

from collections.abc import Iterator

import pytest


@pytest.fixture(scope="module")
def rclpy_ctx() -> Iterator[None]:
    """rclpy initialised for one test module (joins the session's private domain)."""
    import rclpy

    rclpy.init()
    yield
    rclpy.try_shutdown()
