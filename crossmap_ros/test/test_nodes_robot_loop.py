"""The whole loop through poses and tf: instruction -> waypoints -> poses -> motion -> arrival -> next.

graph_localizer (the map source following the robot through tf), robot_sim (a kinematic robot
driving to goal_pose), waypoint_bridge (topic mode) and the navigator run as processes, on a
tiny world whose features fit the shipped model, with no Nav2. The robot's own tf pose is checked
against the nodes the navigator chose; a waypoint the robot cannot reach in time ends the run with
the bridge's reason.
"""

from __future__ import annotations

import importlib.util
import math
import time
import uuid
from pathlib import Path

import pytest

pytest.importorskip("rclpy")

from test_nodes_support import POSITIONS, SCAN, client, nodes, wait_until, write_checkpoint, write_tiny_world  # noqa: E402,F401,I001

from crossmap_ros.eval.success import SUCCESS_DISTANCE  # noqa: E402

SHIPPED_VIEW_DIM = 128  # the shipped CMT's view_dim (weights/embedded/cmt/config.json)
TOLERANCE_M = 0.1  # the bridge's arrival tolerance in these tests


def _result_type():  # type: ignore[no-untyped-def]
    from crossmap_interfaces.action import FollowInstruction

    return FollowInstruction.Result


@pytest.fixture(scope="module")
def world(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_tiny_world(tmp_path_factory.mktemp("world128"), feature_dim=SHIPPED_VIEW_DIM)


@pytest.fixture(scope="module")
def stack(nodes, world, client, tmp_path_factory):  # type: ignore[no-untyped-def]
    """The robot side (map source, kinematic robot, bridge), started once; navigators per test."""
    localizer = nodes.start("graph_localizer", {"world": str(world), "scan": SCAN, "start_node": "a",
                                                "initial_pose_at_start": True, "arrival_radius_m": 0.3,
                                                "use_height": True})
    sim = nodes.start("robot_sim", {"speed_mps": 4.0})
    bridge = nodes.start("waypoint_bridge", {"mode": "topic", "waypoint_timeout_s": 10.0,
                                              "arrival_tolerance_m": TOLERANCE_M})
    assert wait_until(lambda: _pose_or_none(client) is not None, timeout_s=60), (
        localizer.log_text(), sim.log_text())
    return {"localizer": localizer, "sim": sim, "bridge": bridge,
            "walk": write_checkpoint(tmp_path_factory.mktemp("cmt") / "walk", view_dim=SHIPPED_VIEW_DIM)}


def _pose_or_none(client):  # type: ignore[no-untyped-def]
    try:
        return client.robot_pose()
    except LookupError:
        return None


def _at(client, node: str) -> float:  # type: ignore[no-untyped-def]
    """The robot's tf distance on the ground to `node` now."""
    pose = client.robot_pose()
    x, y, _z = POSITIONS[node]
    return math.hypot(pose.translation[0] - x, pose.translation[1] - y)


def _follow(nodes, client, stack, params, instruction: str, max_steps: int):  # type: ignore[no-untyped-def]
    """Reset the robot to a, start a navigator with `params`, follow `instruction`; (result, feedback, log)."""
    navigator = nodes.start("navigator", {"max_steps": max_steps, "arrival_timeout_s": 20.0, **params})
    try:
        client.wait_until_ready(timeout_s=90, speaker=False)
        assert client.reset_robot("a", SCAN, yaw=math.pi / 2).success
        assert wait_until(lambda: _at(client, "a") < 0.01, timeout_s=10), stack["sim"].log_text()
        feedback: list = []
        result = client.follow(instruction, on_feedback=feedback.append, timeout_s=120)
        assert result is not None, navigator.log_text()
        return result, feedback, navigator.log_text()
    finally:
        navigator.stop()


def test_shipped_model_drives_the_robot_through_poses_to_the_chosen_node(nodes, client, stack) -> None:
    Result = _result_type()
    result, feedback, log = _follow(nodes, client, stack, {}, "walk down the corridor and stop at the end", 6)
    # Measured: the shipped model drives a -> b -> c -> d here and stops (a retrained model may
    # choose otherwise; the loop needs a run that moves and stops, whichever nodes it picks).
    assert result.reason == Result.REASON_STOPPED and len(result.path) >= 2, (result.message, log)
    chosen = result.path[-1]
    assert result.stop_node_id == chosen
    # the robot itself (tf, as robot_sim publishes it) ended at the node the policy chose
    assert wait_until(lambda: _at(client, chosen) <= TOLERANCE_M, timeout_s=5), (_at(client, chosen), log)
    assert result.robot_at_stop_node and 0.0 <= result.distance_to_stop_node <= TOLERANCE_M
    assert result.success_radius == SUCCESS_DISTANCE
    assert result.success and "within the 3 m success radius (pose from tf map -> base_link)" in result.message
    assert result.pose_source == "tf map -> base_link" and result.final_pose.header.frame_id == "map"
    assert result.final_pose.pose.position.x == pytest.approx(POSITIONS[chosen][0], abs=TOLERANCE_M)
    # feedback: one per step, the pose from tf, the distance driven growing with the moves
    assert [f.step for f in feedback] == list(range(1, len(feedback) + 1))
    assert all(f.robot_pose.header.frame_id == "map" for f in feedback)
    driven = [f.distance_driven for f in feedback]
    assert driven == sorted(driven)
    assert result.distance_driven == pytest.approx(result.path_length, abs=0.5)


def test_every_move_goes_through_a_pose_and_the_robot_drives_it(nodes, client, stack) -> None:
    """A CMT biased to move takes 3 edges: each one a goal_pose the kinematic robot drives."""
    Result = _result_type()
    result, feedback, log = _follow(nodes, client, stack, {"checkpoint": str(stack["walk"])},
                                    "walk down the corridor", 3)
    assert result.reason == Result.REASON_STEP_LIMIT and len(result.path) == 4, (result.message, log)
    assert not result.success  # the step limit is not a STOP, wherever the robot is
    chosen = result.path[-1]
    assert wait_until(lambda: _at(client, chosen) <= TOLERANCE_M, timeout_s=5)
    assert result.distance_driven == pytest.approx(result.path_length, rel=0.1)
    assert result.path_length >= 6.0  # three edges of 2 m
    moves = [f for f in feedback if f.next_node_id]
    assert [f.next_node_id for f in moves] == list(result.path[1:])
    # each step started where the previous move ended: the pose in feedback is at that node
    for f in moves:
        p = f.robot_pose.pose.position
        node = POSITIONS[f.current_node_id]
        assert math.hypot(p.x - node[0], p.y - node[1]) <= 0.3 + 1e-6  # within the localizer's radius


def test_the_bridge_takes_only_the_running_goals_waypoints(nodes, client, stack) -> None:
    """A waypoint without a goal id (map_server teleoperation) or of a goal that is not running
    moves nothing: the robot stays, and the bridge logs why."""
    assert client.reset_robot("a", SCAN, yaw=math.pi / 2).success
    from crossmap_interfaces.msg import Waypoint
    from geometry_msgs.msg import Point

    client.publish_waypoint("b")
    spoofed = client.node.create_publisher(Waypoint, "next_waypoint", 10)
    assert wait_until(lambda: spoofed.get_subscription_count() > 0)
    spoofed.publish(Waypoint(node_id="b", position=Point(x=0.0, y=2.0, z=1.5), goal_id=str(uuid.uuid4())))
    bridge = stack["bridge"]
    assert wait_until(lambda: "is not the active goal (no goal is active)" in bridge.log_text()), bridge.log_text()
    assert "a waypoint without a goal id is teleoperation" in bridge.log_text()
    time.sleep(0.5)
    assert _at(client, "a") < 0.01  # the robot did not move
    client.node.destroy_publisher(spoofed)


def test_a_waypoint_timeout_aborts_the_run_with_the_reason(nodes, client, stack) -> None:
    """A robot at 0.05 m/s needs 40 s for a 2 m edge, past a 1.5 s waypoint timeout: the run ends
    with the bridge's reason at once, not after the navigator's own arrival timeout."""
    Result = _result_type()
    _replace(nodes, stack, "sim", "robot_sim", {"speed_mps": 0.05})
    _replace(nodes, stack, "bridge", "waypoint_bridge", {"mode": "topic", "waypoint_timeout_s": 1.5,
                                                         "arrival_tolerance_m": TOLERANCE_M})
    try:
        result, _feedback, log = _follow(nodes, client, stack, {"checkpoint": str(stack["walk"])},
                                         "walk down the corridor", 3)
    finally:
        _replace(nodes, stack, "sim", "robot_sim", {"speed_mps": 4.0})
        _replace(nodes, stack, "bridge", "waypoint_bridge", {"mode": "topic", "waypoint_timeout_s": 10.0,
                                                             "arrival_tolerance_m": TOLERANCE_M})
    assert result.reason == Result.REASON_ERROR and not result.success, result.message
    assert "waypoint timeout: not reached within 1.5 s; robot" in result.message, (result.message, log)
    assert list(result.path) == ["a"]
    assert "m from it" in result.message  # says how far the robot still was


def _replace(nodes, stack, key: str, name: str, params: dict) -> None:  # type: ignore[no-untyped-def]
    """Restart one robot-side process with other parameters (a restarted robot_sim takes the
    localizer's latched initialpose, so it starts where the robot was put last)."""
    stack[key].stop()
    stack[key] = nodes.start(name, params)


def test_a_reset_with_no_robot_to_follow_fails_saying_why(nodes, world) -> None:
    """graph_localizer following a robot nobody publishes (tf is global: the stack's robot_sim may
    be running, so the frame is one of its own): the reset answers false after reset_timeout_s."""
    from crossmap_ros.nodes.client import CrossMapClient

    lonely = nodes.start("graph_localizer", {"world": str(world), "scan": SCAN, "reset_timeout_s": 0.5,
                                             "base_frame": "lonely_base_link"}, namespace="/lonely")
    with CrossMapClient("lonely_client", namespace="/lonely") as alone:
        response = alone.reset_robot("b", SCAN, timeout_s=30)
    assert not response.success, lonely.log_text()
    # which frame is missing depends on whether robot_sim's /tf has been discovered yet
    assert response.message.startswith("the robot was not seen at b within 0.5 s of the initialpose: "
                                       "no tf map -> lonely_base_link: frame '"), response.message
    assert "' has not been published" in response.message
    lonely.stop()


@pytest.mark.skipif(importlib.util.find_spec("nav2_msgs") is not None, reason="nav2_msgs is installed here")
def test_nav2_mode_refuses_to_start_without_nav2_msgs(nodes) -> None:
    bridge = nodes.start("waypoint_bridge", {"mode": "nav2"})
    assert bridge.process.wait(timeout=30) == 1
    assert "mode 'nav2' needs the nav2_msgs package" in bridge.log_text()


@pytest.mark.skipif(importlib.util.find_spec("nav2_msgs") is None,
                    reason="nav2_msgs is not importable (the Jazzy PyPI wheels lack it; a stock Jazzy install has it)")
def test_nav2_mode_drives_through_navigate_to_pose(nodes, client, stack) -> None:
    """robot_sim serves NavigateToPose where nav2_msgs exists; the bridge's nav2 mode drives through it."""
    Result = _result_type()
    stack["bridge"].stop()
    nav2_bridge = nodes.start("waypoint_bridge", {"mode": "nav2", "waypoint_timeout_s": 10.0})
    try:
        result, _feedback, log = _follow(nodes, client, stack, {"checkpoint": str(stack["walk"])},
                                         "walk down the corridor", 2)
        assert result.reason == Result.REASON_STEP_LIMIT and len(result.path) == 3, (result.message, log,
                                                                                     nav2_bridge.log_text())
        assert wait_until(lambda: _at(client, result.path[-1]) <= 0.05, timeout_s=5)
    finally:
        nav2_bridge.stop()
        stack["bridge"] = nodes.start("waypoint_bridge", {"mode": "topic", "waypoint_timeout_s": 10.0,
                                                          "arrival_tolerance_m": TOLERANCE_M})


@pytest.mark.skipif(importlib.util.find_spec("nav2_msgs") is None,
                    reason="nav2_msgs is not importable (the Jazzy PyPI wheels lack it; a stock Jazzy install has it)")
def test_a_nav2_waypoint_timeout_cancels_the_goal_and_aborts_the_run(nodes, client, stack) -> None:
    Result = _result_type()
    _replace(nodes, stack, "sim", "robot_sim", {"speed_mps": 0.05})
    _replace(nodes, stack, "bridge", "waypoint_bridge", {"mode": "nav2", "waypoint_timeout_s": 1.5})
    try:
        result, _feedback, log = _follow(nodes, client, stack, {"checkpoint": str(stack["walk"])},
                                         "walk down the corridor", 3)
        assert result.reason == Result.REASON_ERROR, (result.message, log)
        assert "waypoint timeout: not reached within 1.5 s" in result.message
        # the bridge canceled the NavigateToPose goal: the robot stands still short of b
        before = client.robot_pose().translation
        time.sleep(0.5)
        assert client.robot_pose().translation == before and 0.05 < _at(client, "a") < 0.5
    finally:
        _replace(nodes, stack, "sim", "robot_sim", {"speed_mps": 4.0})
        _replace(nodes, stack, "bridge", "waypoint_bridge", {"mode": "topic", "waypoint_timeout_s": 10.0,
                                                             "arrival_tolerance_m": TOLERANCE_M})
