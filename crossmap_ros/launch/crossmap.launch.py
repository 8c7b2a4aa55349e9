"""Launch topo_map_server, navigator and speaker (and RViz with rviz:=true), optionally in a namespace.

  ros2 launch crossmap_ros crossmap.launch.py world:=/path/to/world [checkpoint:=/path/to/cmt]
  ros2 launch crossmap_ros crossmap.launch.py world:=... namespace:=robot1 rviz:=true
  ros2 launch crossmap_ros crossmap.launch.py world:=... robot:=sim    # poses, tf, a kinematic robot
  ros2 launch crossmap_ros crossmap.launch.py world:=... robot:=nav2   # a robot running Nav2

robot:= picks who moves the robot (nodes/launching.py ROBOT_MODES): waypoint (default), map_server's
simulated robot; sim, graph_localizer + waypoint_bridge + robot_sim; nav2, graph_localizer +
waypoint_bridge sending NavigateToPose to the robot's Nav2 (README, "On a robot with Nav2").

The paths, and RViz 2 with rviz:=true, are checked before any node starts: a wrong path or a
missing rviz2 fails the whole launch with its reason, and no node is left running.
Only the node arguments given are passed on (after params_file), so an empty one leaves the value
of params_file, else the node's declared default.
Any node that exits ends the launch (exit code 1 when it failed), so the stack never runs half-started.
"""

from pathlib import Path

from ament_index_python.packages import get_package_share_directory
from launch import LaunchContext, LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction, Shutdown
from launch.events.process import ProcessExited
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from crossmap_ros.nodes import names
from crossmap_ros.nodes.launching import launch_flag, launch_problems, robot_nodes, robot_problems

SHARE = Path(get_package_share_directory("crossmap_ros"))
ARGUMENTS = {
    "world": ("", "world directory (world.json, connectivity/, features/)"),
    "checkpoint": ("", "CMT checkpoint directory (with speaker/ for the CMS); empty: the shipped model"),
    "speaker_checkpoint": ("", "CMS checkpoint directory; empty: <checkpoint>/speaker"),
    "device": ("", "torch device: cpu, cuda, cuda:N; empty: the nodes' default (ros2 param describe)"),
    "namespace": ("", "namespace of every node, topic, service and action (e.g. robot1)"),
    "params_file": (str(SHARE / "config" / "crossmap.yaml"), "parameter file (applied before the arguments)"),
    "rviz": ("false", "also start RViz with config/crossmap.rviz"),
    "robot": ("waypoint", "who moves the robot: waypoint (map_server's simulated robot), sim (poses, tf and "
                          "robot_sim), nav2 (NavigateToPose to the robot's Nav2)"),
    "dds_profile": (str(SHARE / "config" / "fastdds_localhost.xml"),
                    "Fast DDS profile of the nodes (default: 127.0.0.1 only); empty: the environment's"),
}
NODE_PARAMETERS = ("world", "checkpoint", "speaker_checkpoint", "device")  # arguments passed on to the nodes
PROFILE_VARIABLES = ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE")  # Fast DDS 2.x, 3.x
NODE_NAMES = {"map_server": names.MAP_SERVER, "graph_localizer": names.MAP_SERVER, "navigator": names.NAVIGATOR,
              "speaker": names.SPEAKER, "waypoint_bridge": names.WAYPOINT_BRIDGE, "robot_sim": names.ROBOT_SIM}
STOPPED_BY_SIGNAL = (0, -2, -15)  # clean exit, SIGINT, SIGTERM: the launch itself is shutting down


def _end_launch(event: ProcessExited, _context: LaunchContext) -> list[Shutdown]:
    """Any node's exit ends the launch; a failed one raises, so `ros2 launch` exits 1 with the reason."""
    if event.returncode not in STOPPED_BY_SIGNAL:
        raise RuntimeError(f"{event.action.process_details['name']} exited with code {event.returncode}; "
                           "the reason is in its log above")
    return [Shutdown(reason=f"{event.action.process_details['name']} exited")]


def _nodes(context: LaunchContext) -> list[Node]:
    value = {name: LaunchConfiguration(name).perform(context) for name in ARGUMENTS}
    problems = launch_problems(value["world"], value["checkpoint"], value["rviz"]) + robot_problems(value["robot"])
    if problems:
        raise RuntimeError("crossmap.launch.py: " + "; ".join(problems))
    # Only what was given: an empty argument leaves the node's declared default (the one source of defaults).
    overrides = {name: value[name] for name in NODE_PARAMETERS if value[name]}
    dds = {variable: value["dds_profile"] for variable in PROFILE_VARIABLES} if value["dds_profile"] else {}
    nodes = [
        Node(package="crossmap_ros", executable=executable, name=NODE_NAMES[executable], namespace=value["namespace"],
             output="screen", parameters=[mode_params, value["params_file"], overrides], additional_env=dds,
             on_exit=_end_launch)
        for executable, mode_params in robot_nodes(value["robot"])
    ]
    if launch_flag("rviz", value["rviz"]):
        # RViz's tf listener takes the absolute /tf; the stack's tf is the namespace's (nodes/tf.py)
        tf = [("/" + topic, topic) for topic in (names.TF, names.TF_STATIC)]
        nodes.append(Node(package="rviz2", executable="rviz2", namespace=value["namespace"], output="screen",
                          arguments=["-d", str(SHARE / "config" / "crossmap.rviz")], remappings=tf))
    return nodes


def generate_launch_description() -> LaunchDescription:
    arguments = [DeclareLaunchArgument(name, default_value=default, description=description)
                 for name, (default, description) in ARGUMENTS.items()]
    return LaunchDescription([*arguments, OpaqueFunction(function=_nodes)])
