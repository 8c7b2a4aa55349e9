"""The map source contract (docs/ROBOT.md) and what every implementation of it shares.

A map source is the node the navigator calls `topo_map_server`: it knows the topological map
(a world directory's graphs), which node the robot stands at, and the panorama there. It offers
- `~/get_adjacent_edges` (GetAdjacentEdges): the edges leaving a node, with the target poses
  (position and REP 103 yaw) in `map_frame`; an empty node id means the robot's node;
- `panorama` (Panorama, latched): the panorama of the node the robot arrived at, once per arrival;
- `~/reset` (ResetRobot): put the robot at a node (teleport in simulation; re-localise on a robot);
- `~/pose` (PoseStamped, latched), `~/map_markers` (MarkerArray, latched), `~/driven_path` (Path):
  for RViz and operators.

Two implementations: `map_server.MapServer` drives a simulated robot itself (the waypoint
mode), and `graph_localizer.GraphLocalizer` follows a robot that moves by itself (a kinematic
simulator or a real robot under Nav2) through tf. Both publish the world's recorded panoramas
(on a robot: a pre-scanned house; a live camera feature extractor would publish `panorama` in
their place). Headings are R2R's (clockwise from +y) inside and REP 103 yaw on every interface.

All callbacks share the node's default (mutually exclusive) callback group, so the robot state is
only ever touched by one thread at a time.
"""

from __future__ import annotations

import array
import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from crossmap_interfaces.msg import Edge, Panorama
from crossmap_interfaces.srv import GetAdjacentEdges, ResetRobot
from geometry_msgs.msg import Point, PoseStamped
from nav_msgs.msg import Path as PathMsg
from rclpy.node import Node
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

from crossmap_ros.nodes import names
from crossmap_ros.nodes.common import (
    LATCHED_QOS,
    MAP_FRAME,
    PANORAMA_QOS,
    SERVICE_QOS,
    StartupError,
    declare,
    frame_parameter,
    r2r_heading,
    ros_yaw,
)
from crossmap_ros.nodes.frames import Transform
from crossmap_ros.nodes.text import for_log
from crossmap_ros.nodes.tf import pose_msg
from crossmap_ros.world.graph import NavGraph
from crossmap_ros.world.world import World


class TopologicalMapSource(Node):
    """The shared part of a map source: the world, edges, panoramas, reset, markers, pose, driven path.

    A subclass decides how the robot moves: it calls `_arrive` when the robot reached a node and
    may extend `_place` (a reset) through `_placed`.
    """

    def __init__(self) -> None:
        super().__init__(names.MAP_SERVER)
        world_dir = declare(self, "world", "", "World directory (world.json, connectivity/, features/).",
                            read_only=True)
        self._start_scan = declare(self, "scan", "", "Scan (house) to start in; empty: the world's first scan.",
                                   read_only=True)
        self._start_node = declare(self, "start_node", "", "Node the robot starts at; empty: the scan's first node.",
                                   read_only=True)
        self._start_yaw = declare(self, "start_yaw", 0.0, "Robot yaw at start [rad], REP 103 (counter-clockwise "
                                  "from +x).", read_only=True, limits=(-2.0 * math.pi, 2.0 * math.pi))
        self.map_frame = frame_parameter(self, "map_frame", MAP_FRAME, "Global frame of every position, pose, "
                                         "marker and panorama (REP 105 map).")
        panorama_topic = declare(self, "panorama_topic", names.PANORAMA, "Panorama output topic.", read_only=True)
        self._world_dir = world_dir
        self._world = self._load_world(world_dir)

        self._pano_pub = self.create_publisher(Panorama, panorama_topic, PANORAMA_QOS)
        self._pose_pub = self.create_publisher(PoseStamped, names.private(names.POSE), LATCHED_QOS)
        self._map_pub = self.create_publisher(MarkerArray, names.private(names.MAP_MARKERS), LATCHED_QOS)
        self._path_pub = self.create_publisher(PathMsg, names.private(names.DRIVEN_PATH), LATCHED_QOS)
        self.create_service(GetAdjacentEdges, names.private(names.ADJACENT_EDGES), self._on_get_edges,
                            qos_profile=SERVICE_QOS)
        self.create_service(ResetRobot, names.private(names.RESET), self._on_reset, qos_profile=SERVICE_QOS)
        self._graph: NavGraph
        self._node_id = ""
        self._heading = 0.0
        self._driven = PathMsg()
        self._driven_goal = ""
        self._placements = 0  # successful _place calls: the edges answer says it, so a run sees a reset

    def _start(self) -> None:
        """Place the robot where the parameters say (subclasses call it once their own setup is done)."""
        ok, message = self._place(self._start_scan or next(iter(self._world.graphs)), self._start_node,
                                  r2r_heading(self._start_yaw))
        if not ok:
            raise StartupError(f"map_server: {message}")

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
        """Put the robot at a node; publish map (if the scan changed), pose, panorama."""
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
        self._placed()
        if scan_changed:
            self._map_pub.publish(self._markers())
        self._restart_driven_path("")
        self._placements += 1
        self._publish_pose(self._graph.position(node_id), self._heading)
        self._publish_panorama()
        return True, ""

    def _placed(self) -> None:
        """Hook: the robot was just put at `self._node_id` (reset or start)."""

    # -- callbacks ---------------------------------------------------------------------------------
    def _on_get_edges(
        self, request: GetAdjacentEdges.Request, response: GetAdjacentEdges.Response
    ) -> GetAdjacentEdges.Response:
        response.header.stamp = self.get_clock().now().to_msg()
        response.header.frame_id = self.map_frame
        node_id = request.node_id or self._node_id
        if node_id not in self._graph:
            response.success = False
            response.message = f"unknown node {for_log(node_id)} in scan {self._graph.scan}"
            self.get_logger().warning(f"get_adjacent_edges: {response.message}")
            return response
        response.success = True
        response.node_id = node_id
        response.position = point(self._graph.position(node_id))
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

    # -- what subclasses call ----------------------------------------------------------------------
    def _arrive(self, node_id: str, heading: float, position: np.ndarray | None = None) -> None:
        """The robot reached `node_id` facing `heading`: pose, driven path, the node's panorama."""
        self._node_id, self._heading = node_id, heading
        where = self._graph.position(node_id) if position is None else position
        self._publish_pose(where, heading)
        self._driven.poses.append(self._pose(where, heading))
        self._path_pub.publish(self._driven)
        self._publish_panorama()

    def _restart_driven_path(self, goal_id: str) -> None:
        """The driven path (for RViz) restarts at the robot's node on reset and with each new goal."""
        self._driven_goal = goal_id
        self._driven = PathMsg()
        self._driven.header.stamp = self.get_clock().now().to_msg()
        self._driven.header.frame_id = self.map_frame
        self._driven.poses = [self._pose(self._graph.position(self._node_id), self._heading)]
        self._path_pub.publish(self._driven)

    def _now_s(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _edge(self, source: str, target: str) -> Edge:
        heading, elevation, distance = self._graph.relative(source, target)
        return Edge(
            source_id=source, target_id=target, yaw=ros_yaw(heading), elevation=elevation,
            distance=distance, target_position=point(self._graph.position(target)),
        )

    def _publish_panorama(self) -> None:
        features = self._world.features.get(self._graph.scan, self._node_id)
        msg = Panorama(node_id=self._node_id, robot_yaw=ros_yaw(self._heading),
                       num_views=features.shape[0], feature_dim=features.shape[1])
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.header.frame_id = self.map_frame
        msg.features = array.array("f", np.ascontiguousarray(features, dtype=np.float32).tobytes())
        self._pano_pub.publish(msg)

    def _publish_pose(self, position: np.ndarray, heading: float) -> None:
        self._pose_pub.publish(self._pose(position, heading))

    def _pose(self, position: np.ndarray, heading: float) -> PoseStamped:
        return pose_msg(self.map_frame, node_transform(position, heading), self.get_clock().now().to_msg())

    def _markers(self) -> MarkerArray:
        """The scan's nodes (spheres) and edges (lines), replacing whatever was shown before."""
        stamp = self.get_clock().now().to_msg()
        clear = Marker(action=Marker.DELETEALL)
        nodes = Marker(ns="nodes", id=0, type=Marker.SPHERE_LIST, action=Marker.ADD)
        edges = Marker(ns="edges", id=1, type=Marker.LINE_LIST, action=Marker.ADD)
        for marker, size, color in ((nodes, 0.3, (0.1, 0.4, 0.9)), (edges, 0.05, (0.6, 0.6, 0.6))):
            marker.header.stamp, marker.header.frame_id = stamp, self.map_frame
            marker.scale.x = marker.scale.y = marker.scale.z = size
            marker.color = ColorRGBA(r=color[0], g=color[1], b=color[2], a=1.0)
            marker.pose.orientation.w = 1.0
        graph = self._graph
        nodes.points = [point(graph.position(vp)) for vp in graph.nodes]
        edges.points = [point(graph.position(vp)) for edge in graph.graph.edges for vp in edge]
        return MarkerArray(markers=[clear, nodes, edges])


def node_transform(position: Sequence[float] | np.ndarray, heading: float) -> Transform:
    """The pose of a robot at `position` facing R2R `heading`, as map<-base_link."""
    return Transform.planar(float(position[0]), float(position[1]), float(position[2]), ros_yaw(heading))


def point(xyz: Sequence[float] | np.ndarray) -> Point:
    return Point(x=float(xyz[0]), y=float(xyz[1]), z=float(xyz[2]))
