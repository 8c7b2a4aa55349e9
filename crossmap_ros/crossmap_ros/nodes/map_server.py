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

from crossmap_ros.nodes import names
from crossmap_ros.nodes.common import (
    COMMAND_QOS,
    declare,
    follow_parameters,
    frame_parameter,
    spin_nodes,
)
from crossmap_ros.nodes.frames import Transform
from crossmap_ros.nodes.goal_guard import GoalGuard
from crossmap_ros.nodes.text import for_log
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
        follow_parameters(self, {"speed_mps": self._set_speed})
        self._tf = TfBroadcaster(self)
        self._tf.send_static(self.map_frame, self._odom_frame, Transform())  # no drift: odom is map
        self._robot = Transform()  # odom<-base_link, sent on every motion tick
        # Created before the waypoint subscription: when both are ready, the announcement is taken first.
        self._guard = GoalGuard(self)
        self.create_subscription(Waypoint, waypoint_topic, self._on_waypoint, COMMAND_QOS)
        self.create_timer(1.0 / MOTION_RATE_HZ, self._on_motion_tick)

        self._motion: _Motion | None = None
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
    def _on_waypoint(self, msg: Waypoint) -> None:
        reason = self._guard.refusal(msg.goal_id) or self._reject_reason(msg.node_id)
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
