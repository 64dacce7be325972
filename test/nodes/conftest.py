"""rclpy in the test process for the node tests (the nodes themselves run as processes)."""

from __future__ import annotations

from collections.abc import Iterator

import pytest
import rclpy


@pytest.fixture(scope="module")
def rclpy_context() -> Iterator[None]:
    """rclpy initialised for one test module (joins the session's private domain)."""
    rclpy.init()
    yield
    rclpy.try_shutdown()
