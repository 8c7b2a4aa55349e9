"""Which waypoints may move the robot: those of the goal the navigator announced, else teleoperation.

Whatever drives the robot from `next_waypoint` (map_server's simulated robot, waypoint_bridge on
a real one) asks `GoalGuard.refusal(goal_id)`. While the navigator drives a goal, only that goal's
waypoints count, so a third party's waypoint cannot steer the robot mid-run; while idle, waypoints
without a goal id are teleoperation (unless idle_waypoints is false). This guards against mistakes
and casual spoofing on one host; access control proper is SROS2's (README, securing the graph).
"""

from __future__ import annotations

from rclpy.node import Node
from std_msgs.msg import String

from crossmap_ros.nodes import names
from crossmap_ros.nodes.common import LATCHED_QOS, declare
from crossmap_ros.nodes.text import for_log, id_problem


class GoalGuard:
    """Follows the navigator's latched active-goal announcement for `node` (declares its parameters)."""

    def __init__(self, node: Node) -> None:
        self._node = node
        self._topic = declare(
            node, "active_goal_topic", names.of_node(names.NAVIGATOR, names.ACTIVE_GOAL),
            "Latched topic on which the navigator announces the goal it drives.", read_only=True)
        self._idle_waypoints = declare(
            node, "idle_waypoints", True, "Accept waypoints without a goal id while no goal is active "
            "(teleoperation); false: only the announced goal's waypoints move the robot.", read_only=True)
        self._active = ""
        self._announcers: frozenset[tuple[int, ...]] = frozenset()  # _publishers() when it came
        node.create_subscription(String, self._topic, self._on_active_goal, LATCHED_QOS)

    def _on_active_goal(self, msg: String) -> None:
        problem = id_problem(msg.data, "goal id") if msg.data else ""
        if problem:  # a goal id no navigator sends: no waypoint could ever match it
            self._node.get_logger().error(f"active goal {for_log(msg.data)} ignored: {problem}")
            return
        if msg.data != self._active:
            self._node.get_logger().info(f"active goal: {msg.data!r}" if msg.data else "no active goal")
        self._active = msg.data
        self._announcers = self._publishers() if msg.data else frozenset()

    def _publishers(self) -> frozenset[tuple[int, ...]]:
        """Endpoint ids of the publishers on the active-goal topic now."""
        topic = self._node.resolve_topic_name(self._topic, only_expand=True)
        return frozenset(tuple(info.endpoint_gid) for info in self._node.get_publishers_info_by_topic(topic))

    def refusal(self, goal_id: str) -> str:
        """Why a waypoint of `goal_id` may not move the robot ("" when it may)."""
        live = self._publishers()
        # A goal stays active while a publisher that was on the topic when it came is still there
        # (messages do not say which one sent them): a navigator killed mid-run leaves the graph,
        # and its goal goes with it, whoever publishes on the topic later.
        if self._active and not (self._announcers & live if self._announcers else live):
            self._node.get_logger().warning(f"active goal {self._active!r} dropped: its navigator left the graph")
            self._active = ""
        active = self._active
        if active:
            return "" if goal_id == active else f"the active goal is {active!r}, not {for_log(goal_id)}"
        if goal_id:
            return f"goal {for_log(goal_id)} is not the active goal (no goal is active)"
        return "" if self._idle_waypoints else "no goal is active and idle_waypoints is false"
