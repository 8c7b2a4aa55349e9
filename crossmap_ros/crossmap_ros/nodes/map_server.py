"""topo_map_server (console script `map_server`): the simulated robot, one map source of the stack.

It stands in for the robot's localisation and motion: it drives the robot along an edge when a
waypoint names an adjacent node (instantly, or at speed_mps), and publishes tf
map -> odom -> base_link (REP 105; map -> odom is the identity, the simulation has no drift) so
RViz and tf tools see the robot. The map part it shares with the robot-side map source
(graph_localizer) lives in nodes/topo_map.py: edges, panoramas, reset, markers, pose, driven path
(docs/ROBOT.md). The node is named topo_map_server so that it never clashes with Nav2's
occupancy-grid map_server.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from crossmap_interfaces.msg import Waypoint
from std_msgs.msg import String

from crossmap_ros.nodes import names
from crossmap_ros.nodes.common import (
    COMMAND_QOS,
    LATCHED_QOS,
    declare,
    follow_parameters,
    frame_parameter,
    spin_nodes,
)
from crossmap_ros.nodes.frames import Transform
from crossmap_ros.nodes.text import for_log, id_problem
from crossmap_ros.nodes.tf import TfBroadcaster
from crossmap_ros.nodes.topo_map import TopologicalMapSource, node_transform

MOTION_RATE_HZ = 20.0


@dataclass
class _Motion:
    """An edge being driven: the robot is between `source` and `target` until `duration` elapses."""

    source: str
    target: str
    heading: float
    start_s: float
    duration_s: float
    goal_id: str


class MapServer(TopologicalMapSource):
    """Simulated robot on the topological map: waypoint following, tf, and the shared map source."""

    def __init__(self) -> None:
        super().__init__()
        self._speed = declare(self, "speed_mps", 0.0, "Simulated driving speed [m/s]; 0 arrives instantly.",
                              limits=(0.0, 100.0))
        self._odom_frame = frame_parameter(self, "odom_frame", "odom", "Odometry frame (REP 105).")
        self._base_frame = frame_parameter(self, "base_frame", "base_link", "The robot's body frame (REP 105).")
        waypoint_topic = declare(self, "waypoint_topic", names.WAYPOINT, "Waypoint input topic.", read_only=True)
        self._active_goal_topic = declare(
            self, "active_goal_topic", names.of_node(names.NAVIGATOR, names.ACTIVE_GOAL),
            "Latched topic on which the navigator announces the goal it drives.", read_only=True)
        self._idle_waypoints = declare(
            self, "idle_waypoints", True, "Accept waypoints without a goal id while no goal is active "
            "(teleoperation); false: only the announced goal's waypoints move the robot.", read_only=True)
        follow_parameters(self, {"speed_mps": self._set_speed})
        self._tf = TfBroadcaster(self)
        self._tf.send_static(self.map_frame, self._odom_frame, Transform())  # no drift: odom is map
        self._robot = Transform()  # odom<-base_link, sent on every motion tick
        # Created before the waypoint subscription: when both are ready, the announcement is taken first.
        self.create_subscription(String, self._active_goal_topic, self._on_active_goal, LATCHED_QOS)
        self.create_subscription(Waypoint, waypoint_topic, self._on_waypoint, COMMAND_QOS)
        self.create_timer(1.0 / MOTION_RATE_HZ, self._on_motion_tick)

        self._motion: _Motion | None = None
        self._active_goal = ""
        self._announcers: frozenset[tuple[int, ...]] = frozenset()  # _goal_publishers() when it came
        self._start()
        self.get_logger().info(
            f"world {self._world_dir}: {len(self._world.graphs)} scans, features F={self._world.feature_dim}; "
            f"robot at {self._graph.scan}/{self._node_id}, speed {self._speed} m/s; tf "
            f"{self.map_frame} -> {self._odom_frame} -> {self._base_frame}"
        )

    def _set_speed(self, speed: float) -> None:
        """A new speed applies from the next waypoint on (an edge being driven keeps its duration)."""
        self._speed = speed

    def _placed(self) -> None:
        """A reset or the start: any motion is dropped."""
        self._motion = None

    # -- callbacks ---------------------------------------------------------------------------------
    def _on_active_goal(self, msg: String) -> None:
        problem = id_problem(msg.data, "goal id") if msg.data else ""
        if problem:  # a goal id no navigator sends: no waypoint could ever match it
            self.get_logger().error(f"active goal {for_log(msg.data)} ignored: {problem}")
            return
        if msg.data != self._active_goal:
            self.get_logger().info(f"active goal: {msg.data!r}" if msg.data else "no active goal")
        self._active_goal = msg.data
        self._announcers = self._goal_publishers() if msg.data else frozenset()

    def _goal_publishers(self) -> frozenset[tuple[int, ...]]:
        """Endpoint ids of the publishers on the active-goal topic now."""
        topic = self.resolve_topic_name(self._active_goal_topic, only_expand=True)
        return frozenset(tuple(info.endpoint_gid) for info in self.get_publishers_info_by_topic(topic))

    def _on_waypoint(self, msg: Waypoint) -> None:
        reason = self._unauthorised(msg.goal_id) or self._reject_reason(msg.node_id)
        if reason:
            self.get_logger().warning(f"waypoint {for_log(msg.node_id)} (goal {for_log(msg.goal_id)}) rejected: {reason}")
            return
        heading, _elevation, distance = self._graph.relative(self._node_id, msg.node_id)
        if msg.goal_id != self._driven_goal:
            self._restart_driven_path(msg.goal_id)
        if self._speed <= 0.0:
            self._arrive(msg.node_id, heading)
            return
        self._motion = _Motion(self._node_id, msg.node_id, heading, self._now_s(), distance / self._speed, msg.goal_id)

    def _on_motion_tick(self) -> None:
        if self._motion is not None:
            self._move()  # sends tf with the new pose
        else:
            self._send_tf()  # a robot standing still still has a pose in tf (late listeners get it)

    def _send_tf(self) -> None:
        self._tf.send([(self._odom_frame, self._base_frame, self._robot)])

    def _move(self) -> None:
        motion = self._motion
        if motion is None:
            return
        fraction = min(1.0, (self._now_s() - motion.start_s) / max(motion.duration_s, 1e-9))
        if fraction >= 1.0:
            self._arrive(motion.target, motion.heading)
            return
        a, b = self._graph.position(motion.source), self._graph.position(motion.target)
        self._publish_pose(a + fraction * (b - a), motion.heading)

    # -- helpers -----------------------------------------------------------------------------------
    def _reject_reason(self, target: str) -> str:
        if self._motion is not None:
            return f"robot is still driving {self._motion.source} -> {self._motion.target}"
        if not target:
            return "empty node id"
        if target not in self._graph:
            return f"unknown node in scan {self._graph.scan}"
        if not self._graph.has_edge(self._node_id, target):
            return f"not adjacent to the robot's node {self._node_id}"
        return ""

    def _unauthorised(self, goal_id: str) -> str:
        """Why a waypoint of `goal_id` may not move the robot ("" when it may).

        While the navigator drives a goal, only that goal's waypoints count, so a third party's
        waypoint cannot steer the robot mid-run; while idle, waypoints without a goal id are
        teleoperation (unless idle_waypoints is false). This guards against mistakes and casual
        spoofing on one host; access control proper is SROS2's (README, securing the graph).
        """
        live = self._goal_publishers()
        # A goal stays active while a publisher that was on the topic when it came is still there
        # (messages do not say which one sent them): a navigator killed mid-run leaves the graph,
        # and its goal goes with it, whoever publishes on the topic later.
        if self._active_goal and not (self._announcers & live if self._announcers else live):
            self.get_logger().warning(f"active goal {self._active_goal!r} dropped: its navigator left the graph")
            self._active_goal = ""
        active = self._active_goal
        if active:
            return "" if goal_id == active else f"the active goal is {active!r}, not {for_log(goal_id)}"
        if goal_id:
            return f"goal {for_log(goal_id)} is not the active goal (no goal is active)"
        return "" if self._idle_waypoints else "no goal is active and idle_waypoints is false"

    def _arrive(self, node_id: str, heading: float, position: np.ndarray | None = None) -> None:
        self._motion = None
        super()._arrive(node_id, heading, position)

    def _publish_pose(self, position: np.ndarray, heading: float) -> None:
        self._robot = node_transform(position, heading)
        if hasattr(self, "_tf"):  # tf before the panorama: the robot is there when the navigator hears of it
            self._send_tf()
        super()._publish_pose(position, heading)


def main(args: list[str] | None = None) -> int:
    """Console scripts `map_server` and `topo_map_server`."""
    return spin_nodes([MapServer], args)


if __name__ == "__main__":
    raise SystemExit(main())
