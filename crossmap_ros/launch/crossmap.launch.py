"""Launch map_server, navigator and speaker (ROS installs with launch_ros; not runnable from PyPI wheels).

  ros2 launch crossmap_ros crossmap.launch.py world:=/path/to/world checkpoint:=/path/to/cmt
"""

from pathlib import Path

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def generate_launch_description() -> LaunchDescription:
    default_params = str(Path(get_package_share_directory("crossmap_ros")) / "config" / "crossmap.yaml")
    params_file = LaunchConfiguration("params_file")
    overrides = {
        "world": LaunchConfiguration("world"),
        "checkpoint": LaunchConfiguration("checkpoint"),
        "device": LaunchConfiguration("device"),
    }
    arguments = [
        DeclareLaunchArgument("world", description="world directory (world.json, connectivity/, features/)"),
        DeclareLaunchArgument("checkpoint", description="CMT checkpoint directory (with speaker/ for the CMS)"),
        DeclareLaunchArgument("device", default_value="cpu", description="torch device"),
        DeclareLaunchArgument("params_file", default_value=default_params, description="parameter file"),
    ]
    nodes = [
        Node(package="crossmap_ros", executable="map_server", name="map_server", output="screen",
             parameters=[params_file, {"world": overrides["world"]}]),
        Node(package="crossmap_ros", executable="navigator", name="navigator", output="screen",
             parameters=[params_file, {"checkpoint": overrides["checkpoint"], "device": overrides["device"]}]),
        Node(package="crossmap_ros", executable="speaker", name="speaker", output="screen",
             parameters=[params_file, overrides]),
    ]
    return LaunchDescription([*arguments, *nodes])
