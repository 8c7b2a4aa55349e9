"""Node, topic, service and action names of the stack: one place for servers, clients and tests.

All names are relative, so a namespace (`-r __ns:=/robot1`, the launch file's namespace:=) moves
every one of them; `~/NAME` is private to the node that serves it (`<node>/NAME` from outside).
The nodes' `*_topic` and `*_service` parameters default to these names (remapping stays possible).
"""

from __future__ import annotations

MAP_SERVER = "topo_map_server"
NAVIGATOR = "navigator"
SPEAKER = "speaker"

# In the namespace.
PANORAMA = "panorama"  # map server -> navigator: the panorama of the node the robot arrived at
WAYPOINT = "next_waypoint"  # navigator (or teleoperation) -> map server: drive to this neighbour
INSTRUCTION = "nav_instruction"  # anyone -> navigator: the action-less way to give an instruction
DIAGNOSTICS = "diagnostics"  # navigator's status (diagnostic_msgs), the ROS-wide topic name
DESCRIBE_PATH = "describe_path"  # speaker's service

# Private to the map server.
ADJACENT_EDGES = "get_adjacent_edges"  # service
RESET = "reset"  # service
POSE = "pose"
MAP_MARKERS = "map_markers"
DRIVEN_PATH = "driven_path"

# Private to the navigator.
FOLLOW_INSTRUCTION = "follow_instruction"  # action
NAVIGATED_PATH = "path"  # latched: the last path, which the speaker describes on an empty request
ACTIVE_GOAL = "active_goal"  # latched: the goal whose waypoints the map server takes
INSTRUCTION_MARKER = "instruction_marker"


def private(name: str) -> str:
    """`name` under the node that serves it."""
    return f"~/{name}"


def of_node(node: str, name: str) -> str:
    """Another node's private `name`, as a relative name (e.g. navigator/path)."""
    return f"{node}/{name}"
