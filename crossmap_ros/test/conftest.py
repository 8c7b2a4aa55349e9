"""Shared test fixtures: real-data location, and an isolated ROS domain for every test run.

Every ROS process started by a test inherits localhost-only discovery, the loopback-only Fast DDS
profile (config/fastdds_localhost.xml) and a ROS_DOMAIN_ID chosen for this run, so two test runs
on one machine never see each other's nodes and nothing off the machine sees them.
"""

from __future__ import annotations

import os
import random
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[2]
SHARED_DATA = Path(os.environ.get("CROSSMAP_SHARED_DATA", REPO_ROOT.parent / "shared" / "data"))


def _pick_domain_id() -> int:
    """A domain id in the safe 1..101 range, unique enough per run (pid-salted)."""
    return random.Random(os.getpid() ^ int.from_bytes(os.urandom(4), "little")).randint(1, 101)


LOOPBACK_PROFILE = str(REPO_ROOT / "crossmap_ros" / "config" / "fastdds_localhost.xml")

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
# Fast DDS binds to 127.0.0.1 only (2.x reads the first name, 3.x the second).
os.environ["FASTRTPS_DEFAULT_PROFILES_FILE"] = os.environ["FASTDDS_DEFAULT_PROFILES_FILE"] = LOOPBACK_PROFILE
os.environ.setdefault("ROS_DOMAIN_ID", str(_pick_domain_id()))
os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("TRANSFORMERS_OFFLINE", "1")


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """The read-only real data folder; tests that need it skip when it is absent."""
    if not (SHARED_DATA / "matterport" / "connectivity").is_dir():
        pytest.skip(f"real data not found at {SHARED_DATA} (set CROSSMAP_SHARED_DATA)")
    return SHARED_DATA


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """Tests that start ROS processes get one rerun after a failure.

    DDS discovery between freshly started processes has races outside the project's control (a
    request sent before the server has matched the client's reply reader is lost); three
    clean-clone runs of the suite each failed once, each time in a different node test, and each
    passed alone. A second failure is a failure, and a rerun shows as R in pytest's summary.
    """
    for item in items:
        if item.path.name.startswith("test_nodes_"):
            item.add_marker(pytest.mark.flaky(reruns=1, reruns_delay=1))
