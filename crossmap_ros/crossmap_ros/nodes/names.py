"""Node, topic, service and action names of the stack: one place for servers, clients and tests.

All names are relative, so a namespace (`-r __ns:=/robot1`, the launch file's namespace:=) moves
every one of them; `~/NAME` is private to the node that serves it (`<node>/NAME` from outside).
The nodes' `*_topic` and `*_service` parameters default to these names (remapping stays possible).
"""

from __future__ import annotations

MAP_SERVER = "topo_map_server"
NAVIGATOR = "navigator"
SPEAKER = "speaker"
WAYPOINT_BRIDGE = "waypoint_bridge"  # waypoints -> poses for the robot's navigation (goal_pose or Nav2)
ROBOT_SIM = "robot_sim"  # kinematic robot: drives to goal_pose / NavigateToPose goals, publishes tf and odom

# In the namespace.
PANORAMA = "panorama"  # map server -> navigator: the panorama of the node the robot arrived at
WAYPOINT = "next_waypoint"  # navigator (or teleoperation) -> map server: drive to this neighbour
INSTRUCTION = "nav_instruction"  # anyone -> navigator: the action-less way to give an instruction
DIAGNOSTICS = "diagnostics"  # navigator's status (diagnostic_msgs), the ROS-wide topic name
DESCRIBE_PATH = "describe_path"  # speaker's service
WAYPOINT_STATUS = "waypoint_status"  # waypoint_bridge -> navigator: what became of each waypoint

# The robot's navigation stack speaks these (Nav2's and RViz's names, relative like theirs).
GOAL_POSE = "goal_pose"  # geometry_msgs/PoseStamped: RViz's goal tool, Nav2's bt_navigator
NAVIGATE_TO_POSE = "navigate_to_pose"  # nav2_msgs/action/NavigateToPose
INITIAL_POSE = "initialpose"  # geometry_msgs/PoseWithCovarianceStamped: AMCL's (the simulator teleports)
ODOM = "odom"  # nav_msgs/Odometry
# tf, relative like every other name: in the root namespace exactly tf2's /tf and /tf_static; in a
# namespace the robot's own (/robot1/tf), as Nav2's multi-robot launches remap them (nodes/tf.py).
TF = "tf"
TF_STATIC = "tf_static"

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
