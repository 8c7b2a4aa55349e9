"""Which network the nodes' DDS uses: loopback unless the operator opens it (one switch).

Fast DDS binds its receiving sockets on every interface unless a profile says otherwise, so a
node started as the README starts it (a console script, `crossmap demo`) was reachable from the
network unless a wrapper had set the profile. Now every node process and CrossMapClient applies
config/fastdds_localhost.xml (127.0.0.1 only) and ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST before
rclpy starts, unless the environment names a profile of its own or CROSSMAP_DDS_OPEN=1 opens the
graph to the robot's network (then use SROS2: README, "Securing the graph"). No rclpy here.
"""

from __future__ import annotations

import os
import sys
from collections.abc import MutableMapping
from pathlib import Path

OPEN_SWITCH = "CROSSMAP_DDS_OPEN"
PROFILE_VARIABLES = ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE")  # Fast DDS 2.x, 3.x
PROFILE_NAME = "fastdds_localhost.xml"


def loopback_profile() -> Path:
    """The loopback profile: in the source tree, or where `pip install`/colcon put share/config."""
    candidates = [Path(__file__).resolve().parents[2] / "config" / PROFILE_NAME,
                  Path(sys.prefix) / "share" / "crossmap_ros" / "config" / PROFILE_NAME]
    try:
        from ament_index_python.packages import get_package_share_directory

        candidates.append(Path(get_package_share_directory("crossmap_ros")) / "config" / PROFILE_NAME)
    except Exception:  # no ament index (a plain venv): the first two cover it
        pass
    for path in candidates:
        if path.is_file():
            return path
    raise FileNotFoundError(f"{PROFILE_NAME} not found in {', '.join(map(str, candidates))}; reinstall "
                            f"crossmap_ros, or set {OPEN_SWITCH}=1 to run without it")


def apply_network_default(environ: MutableMapping[str, str] = os.environ) -> str:
    """Set the loopback default in `environ` (before rclpy starts); returns what was chosen."""
    if environ.get(OPEN_SWITCH) == "1":
        return f"open ({OPEN_SWITCH}=1)"
    named = [environ[name] for name in PROFILE_VARIABLES if environ.get(name)]
    if named:
        return f"the environment's profile {named[0]}"
    profile = str(loopback_profile())
    for name in PROFILE_VARIABLES:
        environ[name] = profile
    environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    return f"loopback ({profile})"
