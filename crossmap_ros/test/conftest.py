"""Shared test fixtures: real-data location, and an isolated ROS domain for every test run.

Every ROS process started by a test inherits localhost-only discovery and a ROS_DOMAIN_ID chosen
for this run, so two test runs on one machine never see each other's nodes.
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


os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("ROS_DOMAIN_ID", str(_pick_domain_id()))
os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("TRANSFORMERS_OFFLINE", "1")


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """The read-only real data folder; tests that need it skip when it is absent."""
    if not (SHARED_DATA / "matterport" / "connectivity").is_dir():
        pytest.skip(f"real data not found at {SHARED_DATA} (set CROSSMAP_SHARED_DATA)")
    return SHARED_DATA
