"""topo_map_server: a simulated robot on a topological map (any world directory: procedural or Matterport).

It stands in for the robot's localisation and motion: it knows which node the robot is at, serves
the edges leaving a node, publishes the panorama of the robot's node on arrival (and on start and
reset), and drives the robot along an edge when a waypoint names an adjacent node. The node is
named topo_map_server (console script `map_server`) so that it never clashes with Nav2's
occupancy-grid map_server. Headings are R2R's (clockwise from +y) inside and REP 103 yaw on
every interface.

All callbacks share the node's default (mutually exclusive) callback group, so the robot state is
only ever touched by one thread at a time.
"""

from __future__ import annotations

import array
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from crossmap_interfaces.msg import Edge, Panorama, Waypoint
from crossmap_interfaces.srv import GetAdjacentEdges, ResetRobot
from geometry_msgs.msg import Point, Pose, PoseStamped
from nav_msgs.msg import Path as PathMsg
from rclpy.node import Node
from std_msgs.msg import ColorRGBA, String
from visualization_msgs.msg import Marker, MarkerArray

from crossmap_ros.nodes import names
from crossmap_ros.nodes.common import (
    COMMAND_QOS,
    LATCHED_QOS,
    MAP_FRAME,
    PANORAMA_QOS,
    SERVICE_QOS,
    StartupError,
    declare,
    follow_parameters,
    r2r_heading,
    ros_yaw,
    spin_nodes,
)
from crossmap_ros.nodes.text import for_log, id_problem
from crossmap_ros.world.graph import NavGraph
from crossmap_ros.world.world import World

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


class MapServer(Node):
    """Simulated topological map server: edges service, panorama on arrival, waypoint following."""

    def __init__(self) -> None:
        super().__init__(names.MAP_SERVER)
        world_dir = declare(self, "world", "", "World directory (world.json, connectivity/, features/).",
                            read_only=True)
        scan = declare(self, "scan", "", "Scan (house) to start in; empty: the world's first scan.",
                       read_only=True)
        start = declare(self, "start_node", "", "Node the robot starts at; empty: the scan's first node.",
                        read_only=True)
        yaw = declare(self, "start_yaw", 0.0, "Robot yaw at start [rad], REP 103 (counter-clockwise from +x).",
                      read_only=True, limits=(-2.0 * math.pi, 2.0 * math.pi))
        self._speed = declare(self, "speed_mps", 0.0, "Simulated driving speed [m/s]; 0 arrives instantly.",
                              limits=(0.0, 100.0))
        panorama_topic = declare(self, "panorama_topic", names.PANORAMA, "Panorama output topic.", read_only=True)
        waypoint_topic = declare(self, "waypoint_topic", names.WAYPOINT, "Waypoint input topic.", read_only=True)
        self._active_goal_topic = declare(
            self, "active_goal_topic", names.of_node(names.NAVIGATOR, names.ACTIVE_GOAL),
            "Latched topic on which the navigator announces the goal it drives.", read_only=True)
        self._idle_waypoints = declare(
            self, "idle_waypoints", True, "Accept waypoints without a goal id while no goal is active "
            "(teleoperation); false: only the announced goal's waypoints move the robot.", read_only=True)
        follow_parameters(self, {"speed_mps": self._set_speed})
        self._world = self._load_world(world_dir)

        self._pano_pub = self.create_publisher(Panorama, panorama_topic, PANORAMA_QOS)
        self._pose_pub = self.create_publisher(PoseStamped, names.private(names.POSE), LATCHED_QOS)
        self._map_pub = self.create_publisher(MarkerArray, names.private(names.MAP_MARKERS), LATCHED_QOS)
        self._path_pub = self.create_publisher(PathMsg, names.private(names.DRIVEN_PATH), LATCHED_QOS)
        # Created before the waypoint subscription: when both are ready, the announcement is taken first.
        self.create_subscription(String, self._active_goal_topic, self._on_active_goal, LATCHED_QOS)
        self.create_subscription(Waypoint, waypoint_topic, self._on_waypoint, COMMAND_QOS)
        self.create_service(GetAdjacentEdges, names.private(names.ADJACENT_EDGES), self._on_get_edges,
                            qos_profile=SERVICE_QOS)
        self.create_service(ResetRobot, names.private(names.RESET), self._on_reset, qos_profile=SERVICE_QOS)
        self.create_timer(1.0 / MOTION_RATE_HZ, self._on_motion_tick)

        self._graph: NavGraph
        self._node_id = ""
        self._heading = 0.0
        self._motion: _Motion | None = None
        self._active_goal = ""
        self._announcers: frozenset[tuple[int, ...]] = frozenset()  # _goal_publishers() when it came
        self._driven = PathMsg()
        self._driven_goal = ""
        self._placements = 0  # successful _place calls: the edges answer says it, so a run sees a reset
        ok, message = self._place(scan or next(iter(self._world.graphs)), start, r2r_heading(yaw))
        if not ok:
            raise StartupError(f"map_server: {message}")
        self.get_logger().info(
            f"world {world_dir}: {len(self._world.graphs)} scans, features F={self._world.feature_dim}; "
            f"robot at {self._graph.scan}/{self._node_id}, speed {self._speed} m/s"
        )

    def _set_speed(self, speed: float) -> None:
        """A new speed applies from the next waypoint on (an edge being driven keeps its duration)."""
        self._speed = speed

    # -- setup -------------------------------------------------------------------------------------
    @staticmethod
    def _load_world(world_dir: str) -> World:
        if not world_dir:
            raise StartupError("map_server: parameter 'world' (a world directory) is required")
        try:
            world = World.load(Path(world_dir).expanduser())
        except (OSError, ValueError, KeyError) as error:
            raise StartupError(f"map_server: cannot load world {world_dir}: {error}") from None
        if world.features is None:
            raise StartupError(f"map_server: world {world_dir} has no panorama features")
        if not world.graphs:
            raise StartupError(f"map_server: world {world_dir} has no scans")
        return world

    def _place(self, scan: str, node_id: str, heading: float) -> tuple[bool, str]:
        """Teleport the robot (any motion is dropped); publish map (if the scan changed), pose, panorama."""
        graph = self._world.graphs.get(scan)
        if graph is None:
            return False, f"unknown scan {for_log(scan)} (world has {len(self._world.graphs)} scans)"
        node_id = node_id or graph.nodes[0]
        if node_id not in graph:
            return False, f"unknown node {for_log(node_id)} in scan {scan}"
        if not math.isfinite(heading):
            return False, f"heading must be finite, got {heading}"
        scan_changed = getattr(self, "_graph", None) is not graph
        self._graph, self._node_id = graph, node_id
        self._heading = heading % (2.0 * math.pi)
        self._motion = None
        if scan_changed:
            self._map_pub.publish(self._markers())
        self._restart_driven_path("")
        self._placements += 1
        self._publish_pose(self._graph.position(node_id), self._heading)
        self._publish_panorama()
        return True, ""

    # -- callbacks ---------------------------------------------------------------------------------
    def _on_get_edges(
        self, request: GetAdjacentEdges.Request, response: GetAdjacentEdges.Response
    ) -> GetAdjacentEdges.Response:
        node_id = request.node_id or self._node_id
        if node_id not in self._graph:
            response.success = False
            response.message = f"unknown node {for_log(node_id)} in scan {self._graph.scan}"
            self.get_logger().warning(f"get_adjacent_edges: {response.message}")
            return response
        response.success = True
        response.node_id = node_id
        response.position = _point(self._graph.position(node_id))
        response.edges = [self._edge(node_id, target) for target in self._graph.neighbors(node_id)]
        response.placements = self._placements
        return response

    def _on_reset(self, request: ResetRobot.Request, response: ResetRobot.Response) -> ResetRobot.Response:
        ok, message = self._place(request.scan or self._graph.scan, request.node_id, r2r_heading(request.yaw))
        response.success, response.message = ok, message
        response.scan, response.node_id = self._graph.scan, self._node_id
        if ok:
            self.get_logger().info(f"reset: robot at {self._graph.scan}/{self._node_id}")
        else:
            self.get_logger().error(f"reset rejected: {message}")
        return response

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

    def _arrive(self, node_id: str, heading: float) -> None:
        self._motion = None
        self._node_id, self._heading = node_id, heading
        self._publish_pose(self._graph.position(node_id), heading)
        self._driven.poses.append(self._pose(self._graph.position(node_id), heading))
        self._path_pub.publish(self._driven)
        self._publish_panorama()

    def _restart_driven_path(self, goal_id: str) -> None:
        """The driven path (for RViz) restarts at the robot's node on reset and with each new goal."""
        self._driven_goal = goal_id
        self._driven = PathMsg()
        self._driven.header.stamp = self.get_clock().now().to_msg()
        self._driven.header.frame_id = MAP_FRAME
        self._driven.poses = [self._pose(self._graph.position(self._node_id), self._heading)]
        self._path_pub.publish(self._driven)

    def _now_s(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _edge(self, source: str, target: str) -> Edge:
        heading, elevation, distance = self._graph.relative(source, target)
        return Edge(
            source_id=source, target_id=target, yaw=ros_yaw(heading), elevation=elevation,
            distance=distance, target_position=_point(self._graph.position(target)),
        )

    def _publish_panorama(self) -> None:
        features = self._world.features.get(self._graph.scan, self._node_id)
        msg = Panorama(node_id=self._node_id, robot_yaw=ros_yaw(self._heading),
                       num_views=features.shape[0], feature_dim=features.shape[1])
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.header.frame_id = MAP_FRAME
        msg.features = array.array("f", np.ascontiguousarray(features, dtype=np.float32).tobytes())
        self._pano_pub.publish(msg)

    def _publish_pose(self, position: np.ndarray, heading: float) -> None:
        self._pose_pub.publish(self._pose(position, heading))

    def _pose(self, position: np.ndarray, heading: float) -> PoseStamped:
        msg = PoseStamped(pose=Pose(position=_point(position)))
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.header.frame_id = MAP_FRAME
        yaw = ros_yaw(heading)
        msg.pose.orientation.z, msg.pose.orientation.w = math.sin(yaw / 2.0), math.cos(yaw / 2.0)
        return msg

    def _markers(self) -> MarkerArray:
        """The scan's nodes (spheres) and edges (lines), replacing whatever was shown before."""
        stamp = self.get_clock().now().to_msg()
        clear = Marker(action=Marker.DELETEALL)
        nodes = Marker(ns="nodes", id=0, type=Marker.SPHERE_LIST, action=Marker.ADD)
        edges = Marker(ns="edges", id=1, type=Marker.LINE_LIST, action=Marker.ADD)
        for marker, size, color in ((nodes, 0.3, (0.1, 0.4, 0.9)), (edges, 0.05, (0.6, 0.6, 0.6))):
            marker.header.stamp, marker.header.frame_id = stamp, MAP_FRAME
            marker.scale.x = marker.scale.y = marker.scale.z = size
            marker.color = ColorRGBA(r=color[0], g=color[1], b=color[2], a=1.0)
            marker.pose.orientation.w = 1.0
        graph = self._graph
        nodes.points = [_point(graph.position(vp)) for vp in graph.nodes]
        edges.points = [_point(graph.position(vp)) for edge in graph.graph.edges for vp in edge]
        return MarkerArray(markers=[clear, nodes, edges])


def _point(xyz: Sequence[float] | np.ndarray) -> Point:
    return Point(x=float(xyz[0]), y=float(xyz[1]), z=float(xyz[2]))


def main(args: list[str] | None = None) -> int:
    """Console scripts `map_server` and `topo_map_server`."""
    return spin_nodes([MapServer], args)


if __name__ == "__main__":
    raise SystemExit(main())
