"""Poses of waypoints, yaw quaternions, the tf chain lookup, and the /tf type being the real one."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from crossmap_ros.nodes.frames import FrameTree, Transform, normalized, planar_distance, quaternion_yaw, yaw_quaternion

# The RIHS01 hash of tf2_msgs/msg/TFMessage in ROS 2 Jazzy (ros2/geometry2 jazzy, rebuilt here from
# its TFMessage.msg; rmw implementations test against the same golden value).
TF_MESSAGE_HASH = "RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087"


def _close(a: tuple[float, ...], b: tuple[float, ...], tol: float = 1e-9) -> bool:
    return all(math.isclose(x, y, abs_tol=tol) for x, y in zip(a, b, strict=True))


@pytest.mark.parametrize("yaw", [0.0, 0.3, math.pi / 2, -math.pi / 2, 3.0, -3.0, math.pi])
def test_yaw_quaternion_round_trip(yaw: float) -> None:
    q = yaw_quaternion(yaw)
    assert math.isclose(math.hypot(*q), 1.0)
    assert q[0] == q[1] == 0.0  # a ground robot's rotation is about +z only
    assert math.isclose(math.cos(quaternion_yaw(q)), math.cos(yaw), abs_tol=1e-12)
    assert math.isclose(math.sin(quaternion_yaw(q)), math.sin(yaw), abs_tol=1e-12)


def test_known_quaternions() -> None:
    assert _close(yaw_quaternion(0.0), (0.0, 0.0, 0.0, 1.0))
    assert _close(yaw_quaternion(math.pi / 2), (0.0, 0.0, math.sqrt(0.5), math.sqrt(0.5)))
    assert math.isclose(quaternion_yaw(normalized((0.0, 0.0, 2.0, 2.0))), math.pi / 2)
    with pytest.raises(ValueError, match="no direction"):
        normalized((0.0, 0.0, 0.0, 0.0))


def test_compose_and_invert() -> None:
    """map <- odom (1 m along x, turned +90 degrees) then odom <- base (1 m ahead in odom)."""
    map_odom = Transform.planar(1.0, 0.0, 0.0, math.pi / 2)
    odom_base = Transform.planar(1.0, 0.0, 0.0, 0.0)
    map_base = map_odom * odom_base
    assert _close(map_base.translation, (1.0, 1.0, 0.0))  # odom's +x is map's +y
    assert math.isclose(map_base.yaw, math.pi / 2)
    identity = map_base * map_base.inverse()
    assert _close(identity.translation, (0.0, 0.0, 0.0))
    assert math.isclose(identity.yaw, 0.0, abs_tol=1e-12)


def test_frame_tree_chains_map_odom_base() -> None:
    tree = FrameTree()
    tree.set("map", "odom", Transform.planar(2.0, -1.0, 0.0, math.pi))
    tree.set("odom", "base_link", Transform.planar(0.5, 0.0, 0.0, 0.0))
    tree.set("base_link", "camera", Transform.planar(0.1, 0.0, 1.2, 0.0))
    robot = tree.lookup("map", "base_link")
    assert _close(robot.translation, (1.5, -1.0, 0.0))  # odom faces -x in map
    assert math.isclose(abs(robot.yaw), math.pi)
    # across branches: the camera seen from odom, and map seen from the camera (the inverse)
    assert _close(tree.lookup("odom", "camera").translation, (0.6, 0.0, 1.2))
    back = tree.lookup("camera", "map") * tree.lookup("map", "camera")
    assert _close(back.translation, (0.0, 0.0, 0.0))
    # the newest transform of a child wins
    tree.set("odom", "base_link", Transform.planar(1.0, 0.0, 0.0, 0.0))
    assert _close(tree.lookup("map", "base_link").translation, (1.0, -1.0, 0.0))


def test_frame_tree_says_what_is_missing() -> None:
    tree = FrameTree()
    with pytest.raises(LookupError, match="no tf yet"):
        tree.lookup("map", "base_link")
    tree.set("odom", "base_link", Transform())
    with pytest.raises(LookupError, match="'map' has not been published"):
        tree.lookup("map", "base_link")
    tree.set("world", "map", Transform())
    with pytest.raises(LookupError, match="not connected"):
        tree.lookup("map", "base_link")
    with pytest.raises(ValueError, match="two different"):
        tree.set("map", "map", Transform())


def test_planar_distance_ignores_height() -> None:
    assert planar_distance((0.0, 0.0, 1.5), (3.0, 4.0, 0.0)) == 5.0


def test_waypoint_pose_faces_the_edge() -> None:
    pytest.importorskip("rclpy")
    from crossmap_interfaces.msg import Waypoint
    from geometry_msgs.msg import Point

    from crossmap_ros.nodes.waypoint_bridge import waypoint_pose

    msg = Waypoint(node_id="e", position=Point(x=2.0, y=2.0, z=1.5), yaw=0.0, goal_id="")
    pose = waypoint_pose(msg, "world", None)
    assert pose.header.frame_id == "world"
    assert (pose.pose.position.x, pose.pose.position.y, pose.pose.position.z) == (2.0, 2.0, 1.5)
    q = pose.pose.orientation
    assert _close((q.x, q.y, q.z, q.w), (0.0, 0.0, 0.0, 1.0))  # yaw 0: facing +x
    msg.yaw = math.pi / 2
    q = waypoint_pose(msg, "map", None).pose.orientation
    assert math.isclose(quaternion_yaw((q.x, q.y, q.z, q.w)), math.pi / 2)
    msg.yaw = math.nan
    with pytest.raises(ValueError, match="non-finite"):
        waypoint_pose(msg, "map", None)


def test_tf_message_is_the_real_type() -> None:
    """/tf interoperates with tf2_echo, RViz and Nav2 only if TFMessage hashes as the real one."""
    pytest.importorskip("tf2_msgs")
    from ament_index_python.packages import get_package_share_directory

    description = Path(get_package_share_directory("tf2_msgs")) / "msg" / "TFMessage.json"
    hashes = {entry["type_name"]: entry["hash_string"] for entry in json.loads(description.read_text())["type_hashes"]}
    assert hashes["tf2_msgs/msg/TFMessage"] == TF_MESSAGE_HASH
