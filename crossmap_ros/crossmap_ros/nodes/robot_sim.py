"""robot_sim: a kinematic robot that drives to poses, so the whole loop runs without Nav2 or hardware.

It takes goals where a Nav2 robot takes them: `goal_pose` (geometry_msgs/PoseStamped, what RViz's
goal tool and bt_navigator read) and, when nav2_msgs is importable, the `navigate_to_pose` action
(nav2_msgs/action/NavigateToPose). It drives straight to the goal at speed_mps, facing the
direction of travel, and takes the goal's yaw on arrival; a new goal replaces the one being
driven. It publishes tf map -> odom -> base_link (REP 105; map -> odom is the identity: a
simulation has no drift) and nav_msgs/Odometry on `odom`, and teleports to a pose received on
`initialpose` (which graph_localizer publishes on a reset).

No obstacles, no dynamics: what it checks is the interface (frames, poses, arrival), not
navigation quality.
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass
from typing import Any

from geometry_msgs.msg import PoseStamped, PoseWithCovarianceStamped
from nav_msgs.msg import Odometry
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from crossmap_ros.nodes import names
from crossmap_ros.nodes.common import COMMAND_QOS, MAP_FRAME, declare, follow_parameters, frame_parameter, spin_nodes
from crossmap_ros.nodes.frames import Transform, yaw_quaternion
from crossmap_ros.nodes.tf import TfBroadcaster, pose_transform

# initialpose from graph_localizer is latched (a simulator started later still gets it); RViz's pose
# tool publishes it volatile. A transient-local subscription does not match a volatile publisher,
# so both are subscribed (a latched message may then arrive twice: the same teleport).
_LATCHED_INITIAL_POSE = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
                                   durability=DurabilityPolicy.TRANSIENT_LOCAL)
_POLL_S = 0.05  # how often an action goal looks at its progress


@dataclass
class _Goal:
    """A pose being driven to; `done` is set with `outcome` ("arrived", "replaced", "canceled")."""

    target: Transform
    source: str
    done: threading.Event
    outcome: str = ""


class RobotSim(Node):
    """Kinematic robot: goal_pose and NavigateToPose in, tf and odometry out."""

    def __init__(self) -> None:
        super().__init__(names.ROBOT_SIM)
        self._speed = declare(self, "speed_mps", 1.0, "Driving speed [m/s].", limits=(0.001, 100.0))
        rate = declare(self, "rate_hz", 20.0, "Simulation and tf rate [Hz].", read_only=True, limits=(1.0, 1000.0))
        self._map_frame = frame_parameter(self, "map_frame", MAP_FRAME, "Global frame goals are given in (REP 105).")
        self._odom_frame = frame_parameter(self, "odom_frame", "odom", "Odometry frame (REP 105).")
        self._base_frame = frame_parameter(self, "base_frame", "base_link", "The robot's body frame (REP 105).")
        start = (declare(self, "start_x", 0.0, "Start x in the map frame [m].", read_only=True, limits=(-1e6, 1e6)),
                 declare(self, "start_y", 0.0, "Start y in the map frame [m].", read_only=True, limits=(-1e6, 1e6)),
                 declare(self, "start_z", 0.0, "Start z in the map frame [m].", read_only=True, limits=(-1e6, 1e6)))
        yaw = declare(self, "start_yaw", 0.0, "Start yaw [rad] (REP 103).", read_only=True,
                      limits=(-2.0 * math.pi, 2.0 * math.pi))
        goal_topic = declare(self, "goal_topic", names.GOAL_POSE, "PoseStamped goal input topic.", read_only=True)
        follow_parameters(self, {"speed_mps": lambda value: setattr(self, "_speed", value)})

        self._lock = threading.Lock()
        self._pose = Transform.planar(start[0], start[1], start[2], yaw)
        self._goal: _Goal | None = None
        self._moving = False
        self._dt = 1.0 / rate
        self._tf = TfBroadcaster(self)
        self._tf.send_static(self._map_frame, self._odom_frame, Transform())
        self._odom_pub = self.create_publisher(Odometry, names.ODOM, 10)
        self.create_subscription(PoseStamped, goal_topic, self._on_goal_pose, COMMAND_QOS)
        for qos in (_LATCHED_INITIAL_POSE, COMMAND_QOS):
            self.create_subscription(PoseWithCovarianceStamped, names.INITIAL_POSE, self._on_initial_pose, qos)
        self.create_timer(self._dt, self._on_tick)
        self._action = self._navigate_to_pose_server()
        self.get_logger().info(
            f"kinematic robot at ({start[0]:.2f}, {start[1]:.2f}) in {self._map_frame}, {self._speed} m/s; goals on "
            f"{goal_topic}" + (f" and {names.NAVIGATE_TO_POSE} (NavigateToPose)" if self._action else
                               " (NavigateToPose off: nav2_msgs is not importable)"))

    def _navigate_to_pose_server(self) -> Any:
        """The NavigateToPose action server, or None where nav2_msgs is not installed."""
        try:
            from nav2_msgs.action import NavigateToPose
        except ImportError:
            return None
        from rclpy.action import ActionServer, CancelResponse, GoalResponse

        self._nav2_action = NavigateToPose
        return ActionServer(self, NavigateToPose, names.NAVIGATE_TO_POSE, self._execute_navigate,
                            goal_callback=lambda _goal: GoalResponse.ACCEPT,
                            cancel_callback=lambda _goal: CancelResponse.ACCEPT,
                            callback_group=ReentrantCallbackGroup())

    # -- inputs ------------------------------------------------------------------------------------
    def _target(self, msg: PoseStamped, source: str) -> Transform | None:
        frame = msg.header.frame_id or self._map_frame
        if frame != self._map_frame:
            self.get_logger().error(f"{source} goal ignored: it is in frame {frame!r}; this robot takes goals "
                                    f"in {self._map_frame!r}")
            return None
        try:
            return pose_transform(msg.pose)
        except ValueError as error:
            self.get_logger().error(f"{source} goal ignored: {error}")
            return None

    def _drive_to(self, target: Transform, source: str) -> _Goal:
        goal = _Goal(target, source, threading.Event())
        with self._lock:
            previous, self._goal = self._goal, goal
        if previous is not None:
            self._end(previous, "replaced")
        x, y, _z = target.translation
        self.get_logger().info(f"driving to ({x:.2f}, {y:.2f}) yaw {target.yaw:.2f} ({source})")
        return goal

    def _on_goal_pose(self, msg: PoseStamped) -> None:
        target = self._target(msg, names.GOAL_POSE)
        if target is not None:
            self._drive_to(target, names.GOAL_POSE)

    def _on_initial_pose(self, msg: PoseWithCovarianceStamped) -> None:
        frame = msg.header.frame_id or self._map_frame
        if frame != self._map_frame:
            self.get_logger().error(f"initialpose ignored: frame {frame!r} is not {self._map_frame!r}")
            return
        try:
            pose = pose_transform(msg.pose.pose)
        except ValueError as error:
            self.get_logger().error(f"initialpose ignored: {error}")
            return
        with self._lock:
            goal, self._goal = self._goal, None
            self._pose = Transform(pose.translation, yaw_quaternion(pose.yaw))  # upright, as a ground robot
        if goal is not None:
            self._end(goal, "canceled")
        x, y, _z = pose.translation
        self.get_logger().info(f"teleported to ({x:.2f}, {y:.2f}) yaw {pose.yaw:.2f} (initialpose)")

    # -- motion ------------------------------------------------------------------------------------
    def _on_tick(self) -> None:
        with self._lock:
            arrived = self._step(self._dt)
            speed = self._speed if self._goal is not None else 0.0
            pose = self._pose
        if arrived is not None:
            self._end(arrived, "arrived")
        self._tf.send([(self._odom_frame, self._base_frame, pose)])
        self._publish_odometry(pose, speed)

    def _step(self, dt: float) -> _Goal | None:
        """Move toward the goal by speed * dt (lock held); the goal when it was reached."""
        goal = self._goal
        if goal is None:
            return None
        here, there = self._pose.translation, goal.target.translation
        delta = [b - a for a, b in zip(here, there)]
        remaining = math.sqrt(sum(d * d for d in delta))
        step = self._speed * dt
        if remaining <= step:
            self._pose = Transform(there, yaw_quaternion(goal.target.yaw))
            self._goal = None
            return goal
        f = step / remaining
        moved = (here[0] + f * delta[0], here[1] + f * delta[1], here[2] + f * delta[2])
        heading = math.atan2(delta[1], delta[0]) if math.hypot(delta[0], delta[1]) > 1e-9 else self._pose.yaw
        self._pose = Transform(moved, yaw_quaternion(heading))
        return None

    def _end(self, goal: _Goal, outcome: str) -> None:
        goal.outcome = outcome
        goal.done.set()
        if outcome == "arrived":
            self.get_logger().info(f"arrived ({goal.source})")

    def _publish_odometry(self, pose: Transform, speed: float) -> None:
        msg = Odometry()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.header.frame_id, msg.child_frame_id = self._odom_frame, self._base_frame
        p, q = msg.pose.pose.position, msg.pose.pose.orientation
        p.x, p.y, p.z = pose.translation
        q.x, q.y, q.z, q.w = pose.rotation
        msg.twist.twist.linear.x = speed  # body frame: straight ahead
        self._odom_pub.publish(msg)

    # -- NavigateToPose ----------------------------------------------------------------------------
    def _execute_navigate(self, goal_handle: Any) -> Any:
        """Drive to the goal's pose; feedback every _POLL_S; SUCCEEDED on arrival, else ABORTED/CANCELED."""
        action = self._nav2_action
        result = action.Result()
        target = self._target(goal_handle.request.pose, names.NAVIGATE_TO_POSE)
        if target is None:
            result.error_code, result.error_msg = 1, "goal pose not in the map frame or not finite"
            goal_handle.abort()
            return result
        goal = self._drive_to(target, names.NAVIGATE_TO_POSE)
        started = time.monotonic()
        while not goal.done.wait(_POLL_S):
            if goal_handle.is_cancel_requested:
                with self._lock:
                    if self._goal is goal:
                        self._goal = None
                goal_handle.canceled()
                return result
            feedback = action.Feedback()
            with self._lock:
                pose = self._pose
            here, there = pose.translation, target.translation
            feedback.distance_remaining = float(math.dist(here, there))
            feedback.current_pose.header.frame_id = self._map_frame
            feedback.current_pose.header.stamp = self.get_clock().now().to_msg()
            p, q = feedback.current_pose.pose.position, feedback.current_pose.pose.orientation
            p.x, p.y, p.z = here
            q.x, q.y, q.z, q.w = pose.rotation
            elapsed = time.monotonic() - started
            feedback.navigation_time.sec, feedback.navigation_time.nanosec = int(elapsed), int(elapsed % 1 * 1e9)
            goal_handle.publish_feedback(feedback)
        if goal.outcome == "arrived":
            goal_handle.succeed()
        else:
            result.error_code, result.error_msg = 2, f"goal {goal.outcome} before arrival"
            goal_handle.abort()
        return result


def main(args: list[str] | None = None) -> int:
    """Console script `robot_sim`."""
    return spin_nodes([RobotSim], args)


if __name__ == "__main__":
    raise SystemExit(main())
