"""Fixtures shared by the test modules (plain helpers live in ``tests/rosgraph.py``)."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest
from hypothesis import HealthCheck, settings

# Tests assert behaviour, never speed: no per-example deadline and no "too slow" health check,
# which a loaded machine (CI beside other work) trips at random.
settings.register_profile(
    "vsr", deadline=None, suppress_health_check=[HealthCheck.too_slow], print_blob=True
)
settings.load_profile("vsr")


@pytest.fixture
def ros(tmp_path: Path) -> Iterator[object]:
    """A private ROS domain with a test node; node processes started on it stop at the end."""
    pytest.importorskip("rclpy")
    from rosgraph import RosHarness

    harness = RosHarness(tmp_path)
    try:
        yield harness
    finally:
        harness.close()


@pytest.fixture
def ros_domain() -> Iterator[int]:
    """A ``ROS_DOMAIN_ID`` reserved for this test (for ``vsr episode --domain-id``)."""
    from rosgraph import release_domain, reserve_domain

    domain = reserve_domain()
    try:
        yield domain
    finally:
        release_domain(domain)
