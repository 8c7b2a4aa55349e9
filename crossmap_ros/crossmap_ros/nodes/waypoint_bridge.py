"""waypoint_bridge: hands each waypoint of the navigator to the robot's navigation as a pose.

The navigator chooses graph nodes (`next_waypoint`, crossmap_interfaces/Waypoint); a robot's
navigation stack takes poses. This node turns a waypoint into a geometry_msgs/PoseStamped in
global_frame (the node's position, facing the yaw of the edge being driven) and
- mode `topic`: publishes it on `goal_pose` (RViz's goal tool, Nav2's bt_navigator, robot_sim)
  and decides arrival from tf: global_frame <- base_frame within arrival_tolerance_m on the
  ground plane;
- mode `nav2`: sends it as a nav2_msgs/action/NavigateToPose goal and takes Nav2's result as the
  arrival (nav2_msgs must be importable: a stock Jazzy install has it, the PyPI wheels do not; the
  node refuses to start without it, naming the package).
Like map_server, it takes only the waypoints of the goal the navigator announced
(nodes/goal_guard.py); a waypoint without a goal id (map_server's teleoperation) carries a node
id but no pose, so it is refused here: drive a real robot by hand with RViz's goal tool or Nav2. Each waypoint has waypoint_timeout_s; what became of it (SENT, ARRIVED, FAILED with the reason)
goes out on `waypoint_status`, and the navigator ends its run with that reason on FAILED.

It is a node of its own, not a mode of the navigator, so the navigator stays robot-agnostic (and
its process keeps the model alone), the robot side can be swapped (e.g. for a fleet manager that
reads Waypoint itself) without touching the policy, and a teleoperated waypoint goes the same way.
"""

from __future__ import annotations

import importlib
import math
from dataclasses import dataclass
from typing import Any

from crossmap_interfaces.msg import Waypoint, WaypointStatus
from geometry_msgs.msg import PoseStamped
from rclpy.node import Node

from crossmap_ros.nodes import names
from crossmap_ros.nodes.common import (
    COMMAND_QOS,
    MAP_FRAME,
    StartupError,
    declare,
    follow_parameters,
    frame_parameter,
    spin_nodes,
)
from crossmap_ros.nodes.frames import Transform, planar_distance
from crossmap_ros.nodes.goal_guard import GoalGuard
from crossmap_ros.nodes.text import for_log
from crossmap_ros.nodes.tf import TfLookup, pose_msg

MODES = ("topic", "nav2")
_TICK_S = 0.1  # arrival and timeout checks
_NO_GOAL = ("a waypoint without a goal id is teleoperation of map_server's simulated robot; its position "
            "is not known here (send the pose on goal_pose, e.g. with RViz's goal tool)")


def waypoint_pose(msg: Waypoint, frame: str, stamp: Any) -> PoseStamped:
    """The pose a robot drives to for a waypoint: the node's position, facing the edge's yaw.

    ValueError for a position or yaw that is not finite (nothing a navigation stack should get).
    """
    p = msg.position
    values = (p.x, p.y, p.z, msg.yaw)
    if not all(math.isfinite(v) for v in values):
        raise ValueError(f"waypoint {for_log(msg.node_id)} has a non-finite position or yaw {values}")
    return pose_msg(frame, Transform.planar(p.x, p.y, p.z, msg.yaw), stamp)


def nav2_action_type() -> Any:
    """nav2_msgs/action/NavigateToPose, or ImportError."""
    return importlib.import_module("nav2_msgs.action").NavigateToPose


@dataclass
class _Pending:
    """The waypoint being driven to."""

    waypoint: Waypoint
    pose: PoseStamped
    deadline_s: float
    handle: Any = None  # nav2: the accepted goal's handle
    server_wait_s: float = 0.0  # nav2: when the goal is sent at the latest (server still missing)
    sent: bool = False
    gap: float = math.nan  # topic mode: the robot's last distance to the pose


class WaypointBridge(Node):
    """Waypoints in, poses (goal_pose or NavigateToPose) out, arrival and failure reported."""

    def __init__(self) -> None:
        super().__init__(names.WAYPOINT_BRIDGE)
        self._mode = declare(self, "mode", "topic", "How poses reach the robot: topic (PoseStamped on goal_topic, "
                             "arrival from tf) or nav2 (NavigateToPose action, arrival from Nav2's result).",
                             read_only=True)
        if self._mode not in MODES:
            raise StartupError(f"waypoint_bridge: parameter 'mode' must be one of {', '.join(MODES)}, got "
                               f"{self._mode!r}")
        self._frame = frame_parameter(self, "global_frame", MAP_FRAME, "Frame of the poses sent (REP 105 map).")
        self._base_frame = frame_parameter(self, "base_frame", "base_link", "The robot's body frame (topic "
                                           "mode: arrival is looked up in tf).")
        self._timeout = declare(self, "waypoint_timeout_s", 60.0, "A waypoint not reached within this time "
                                "FAILS (the goal is canceled) [s].", limits=(0.1, 3600.0))
        self._tolerance = declare(self, "arrival_tolerance_m", 0.25, "topic mode: arrived when the robot "
                                  "is this close to the pose on the ground plane [m].", limits=(0.001, 10.0))
        self._server_timeout = declare(self, "server_timeout_s", 5.0, "nav2 mode: wait this long for the "
                                       "NavigateToPose server before the waypoint FAILS [s].", limits=(0.1, 600.0))
        waypoint_topic = declare(self, "waypoint_topic", names.WAYPOINT, "Waypoint input topic.", read_only=True)
        status_topic = declare(self, "status_topic", names.WAYPOINT_STATUS, "WaypointStatus output topic.",
                               read_only=True)
        goal_topic = declare(self, "goal_topic", names.GOAL_POSE, "topic mode: PoseStamped output topic.",
                             read_only=True)
        action_name = declare(self, "action_name", names.NAVIGATE_TO_POSE, "nav2 mode: NavigateToPose action.",
                              read_only=True)
        follow_parameters(self, {
            "waypoint_timeout_s": lambda value: setattr(self, "_timeout", value),
            "arrival_tolerance_m": lambda value: setattr(self, "_tolerance", value),
            "server_timeout_s": lambda value: setattr(self, "_server_timeout", value),
        })
        self._status_pub = self.create_publisher(WaypointStatus, status_topic, COMMAND_QOS)
        self._guard = GoalGuard(self)  # before the waypoint subscription: the announcement is taken first
        self._goal_pub = None
        self._nav2: Any = None
        self._tf: TfLookup | None = None
        if self._mode == "nav2":
            try:
                self._action_type = nav2_action_type()
            except ImportError as error:
                raise StartupError(
                    f"waypoint_bridge: mode 'nav2' needs the nav2_msgs package (nav2_msgs/action/NavigateToPose), "
                    f"which is not importable here ({error}); source a ROS 2 Jazzy install with Nav2 "
                    "(apt install ros-jazzy-nav2-msgs) or use mode:=topic") from None
            from rclpy.action import ActionClient

            self._nav2 = ActionClient(self, self._action_type, action_name)
            target = f"NavigateToPose on {action_name}"
        else:
            self._goal_pub = self.create_publisher(PoseStamped, goal_topic, COMMAND_QOS)
            self._tf = TfLookup(self)
            target = f"{goal_topic}, arrival within {self._tolerance} m from tf ({self._tf.backend})"
        self._pending: _Pending | None = None
        self._tf_problem = ""  # why the last tf lookup failed, for a timeout's message
        self._action_name = action_name
        self.create_subscription(Waypoint, waypoint_topic, self._on_waypoint, COMMAND_QOS)
        self.create_timer(_TICK_S, self._on_tick)
        self.get_logger().info(f"waypoints from {waypoint_topic} -> poses in {self._frame} via {target}; "
                               f"{self._timeout} s per waypoint")

    # -- waypoints ---------------------------------------------------------------------------------
    def _on_waypoint(self, msg: Waypoint) -> None:
        refusal = self._guard.refusal(msg.goal_id) or ("" if msg.goal_id else _NO_GOAL)
        if refusal:
            self.get_logger().warning(f"waypoint {for_log(msg.node_id)} (goal {for_log(msg.goal_id)}) rejected: "
                                      f"{refusal}")
            return
        try:
            pose = waypoint_pose(msg, self._frame, self.get_clock().now().to_msg())
        except ValueError as error:
            self._report(msg, PoseStamped(), WaypointStatus.FAILED, str(error))
            return
        previous, now = self._pending, self._now_s()
        if previous is not None and self._nav2 is not None and previous.handle is not None:
            previous.handle.cancel_goal_async()  # Nav2 would pre-empt it too; this makes it explicit
        self._pending = _Pending(msg, pose, now + self._timeout, server_wait_s=now + self._server_timeout)
        if self._goal_pub is not None:
            self._goal_pub.publish(pose)
            self._pending.sent = True
            self._report(msg, pose, WaypointStatus.SENT, "")
        else:
            self._send_nav2(self._pending)

    def _send_nav2(self, pending: _Pending) -> None:
        if not self._nav2.server_is_ready():
            return  # retried by the tick until server_wait_s
        goal = self._action_type.Goal(pose=pending.pose)
        pending.sent = True
        future = self._nav2.send_goal_async(goal)
        future.add_done_callback(lambda f: self._on_goal_response(pending, f))
        self._report(pending.waypoint, pending.pose, WaypointStatus.SENT, "")

    def _on_goal_response(self, pending: _Pending, future: Any) -> None:
        handle = future.result()
        if pending is not self._pending:
            if handle.accepted:
                handle.cancel_goal_async()
            return
        if not handle.accepted:
            self._fail(pending, "Nav2 rejected the NavigateToPose goal")
            return
        pending.handle = handle
        handle.get_result_async().add_done_callback(lambda f: self._on_result(pending, f))

    def _on_result(self, pending: _Pending, future: Any) -> None:
        from action_msgs.msg import GoalStatus

        if pending is not self._pending:
            return
        answer = future.result()
        if answer.status == GoalStatus.STATUS_SUCCEEDED:
            self._pending = None
            self._report(pending.waypoint, pending.pose, WaypointStatus.ARRIVED, "")
            return
        state = {GoalStatus.STATUS_ABORTED: "aborted", GoalStatus.STATUS_CANCELED: "canceled"}.get(
            answer.status, f"ended with status {answer.status}")
        detail = f": error {answer.result.error_code} {answer.result.error_msg}".rstrip() if answer.result else ""
        self._fail(pending, f"Nav2 {state} the NavigateToPose goal{detail}")

    def _on_tick(self) -> None:
        pending = self._pending
        if pending is None:
            return
        now = self._now_s()
        if self._nav2 is not None and not pending.sent:
            if now < pending.server_wait_s:
                self._send_nav2(pending)
                return
            self._fail(pending, f"NavigateToPose server {self._action_name} not available within "
                                f"{self._server_timeout:.1f} s (is Nav2's bt_navigator running?)")
            return
        if self._tf is not None and self._arrived(pending):
            self._pending = None
            self._report(pending.waypoint, pending.pose, WaypointStatus.ARRIVED, "")
            return
        if now >= pending.deadline_s:
            if pending.handle is not None:
                pending.handle.cancel_goal_async()
            where = f"; robot {pending.gap:.2f} m from it" if math.isfinite(pending.gap) else ""
            where += f" ({self._tf_problem})" if self._tf is not None and self._tf_problem else ""
            self._fail(pending, f"waypoint timeout: not reached within {self._timeout:.1f} s{where}")

    def _arrived(self, pending: _Pending) -> bool:
        try:
            robot = self._tf.lookup(self._frame, self._base_frame)
        except LookupError as error:
            self._tf_problem = f"no tf {self._frame} -> {self._base_frame}: {error}"
            return False
        self._tf_problem = ""
        p = pending.pose.pose.position
        pending.gap = planar_distance(robot.translation, (p.x, p.y, p.z))
        return pending.gap <= self._tolerance

    # -- outputs -----------------------------------------------------------------------------------
    def _fail(self, pending: _Pending, reason: str) -> None:
        if self._pending is pending:
            self._pending = None
        message = f"waypoint {for_log(pending.waypoint.node_id)}: {reason}"
        self.get_logger().error(message)
        self._report(pending.waypoint, pending.pose, WaypointStatus.FAILED, message)

    def _report(self, waypoint: Waypoint, pose: PoseStamped, status: int, message: str) -> None:
        msg = WaypointStatus(goal_id=waypoint.goal_id, node_id=waypoint.node_id, status=status, message=message,
                             pose=pose)
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.header.frame_id = self._frame
        self._status_pub.publish(msg)

    def _now_s(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9


def main(args: list[str] | None = None) -> int:
    """Console script `waypoint_bridge`."""
    return spin_nodes([WaypointBridge], args)


if __name__ == "__main__":
    raise SystemExit(main())
