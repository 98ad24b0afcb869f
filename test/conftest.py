"""Test harness: DDS stays on loopback, each test run gets its own ROS domain id, deadlines
scale."""

import os
import sys
from pathlib import Path

import pytest
from hypothesis import HealthCheck, settings
from timing import SCALE

from wifi_loop_closure.dds_shm import clean_stale

# Fast DDS multicasts on every interface by default; that traffic is forbidden here.
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
if "ROS_DOMAIN_ID" not in os.environ:
    os.environ["ROS_DOMAIN_ID"] = str(1 + os.getpid() % 100)

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared"

# Hypothesis' default 200 ms per-example deadline and its too-slow health check are timing
# assertions: on a loaded machine they fail tests whose property holds. Speed is for make bench.
settings.register_profile("wlc", deadline=None, suppress_health_check=[HealthCheck.too_slow])
settings.load_profile("wlc")


_SHM_CLEANED = pytest.StashKey["object"]()


@pytest.hookimpl(tryfirst=True)
def pytest_configure(config: pytest.Config) -> None:
    # pytest-timeout's hang guard is a deadline like any other: pytest.ini gives it at scale 1.
    # tryfirst: pytest-timeout reads the option in its own pytest_configure.
    if getattr(config.option, "timeout", "absent") is None and config.getini("timeout"):
        config.option.timeout = float(config.getini("timeout")) * SCALE
    # A ROS process killed earlier (a hang guard, a crashed run) leaves Fast DDS shared-memory
    # files; one it left half-initialised makes every later rclpy.create_node spin forever,
    # which no timeout can interrupt. The controller clears what no live process holds, and
    # the lock-less ports and segments of earlier runs (a minute old), once.
    if not hasattr(config, "workerinput"):
        config.stash[_SHM_CLEANED] = clean_stale(unused_older_than_s=60.0)


def pytest_report_header(config: pytest.Config) -> str | None:
    result = config.stash.get(_SHM_CLEANED, None)
    if result is None:
        return None
    return f"fast dds shm: {result.stale_objects} stale removed, {result.in_use} in use"


@pytest.fixture(autouse=True)
def _release_ros_domains():
    """The ROS domain ids a test claimed (node_testutil.domain_id) are freed when it ends."""
    yield
    testutil = sys.modules.get("node_testutil")
    if testutil is not None:
        testutil.release_domains()
        clean_stale()  # what this test's killed processes left, before the next one starts
