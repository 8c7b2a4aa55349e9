"""topo_map_server (console script `graph_localizer`): the map source for a robot that moves by itself.

Where the robot is driven by its own navigation (Nav2 on a real robot, or robot_sim), this node
follows it through tf instead of moving it: it looks up `map_frame` <- `base_frame` at rate_hz
and says the robot is at a node once the robot is within arrival_radius_m of it: on the ground
plane (Nav2's goal checker measures the same way; a 2-D map is one floor), or in 3-D with
use_height for a robot whose tf carries the graph's heights (robot_sim's does; nodes stacked
on a staircase are told apart only so). It then publishes that node's panorama, so the
navigator's next step runs. Candidates are the robot's node and its neighbours first, then any
node of the scan.

A reset (`~/reset`, and the start with initial_pose_at_start) publishes the node's pose on
`initialpose`: robot_sim teleports there; on a real robot AMCL re-localises there. Until the
robot is seen at that node, facing the yaw asked for, no panorama is published, so the navigator
never takes a node's panorama while the robot stands elsewhere; a reset answers once the robot is
seen there (with the new panorama out), or fails after reset_timeout_s saying where it is.

The panoramas are the world's recorded ones (a pre-scanned house, as R2R's). The contract
this node implements is in nodes/topo_map.py and docs/ROBOT.md.
"""

from __future__ import annotations

import math
import time

import numpy as np
from crossmap_interfaces.srv import ResetRobot
from geometry_msgs.msg import PoseWithCovarianceStamped

from crossmap_ros.nodes import names
from crossmap_ros.nodes.common import (
    LATCHED_QOS,
    declare,
    follow_parameters,
    frame_parameter,
    r2r_heading,
    spin_nodes,
)
from crossmap_ros.nodes.frames import planar_distance
from crossmap_ros.nodes.tf import TfLookup
from crossmap_ros.nodes.topo_map import TopologicalMapSource

_WAIT_LOG_S = 5.0  # how often "waiting for the robot to reach ..." is logged
_RESET_POLL_S = 0.02  # a reset looks at tf this often until the robot is at the node
_YAW_TOLERANCE = 0.3  # [rad] a placed robot counts as there once it faces the yaw asked for this closely


class GraphLocalizer(TopologicalMapSource):
    """Map source that localises the robot onto graph nodes from tf."""

    def __init__(self) -> None:
        super().__init__()
        self._base_frame = frame_parameter(self, "base_frame", "base_link", "The robot's body frame (REP 105).")
        self._radius = declare(self, "arrival_radius_m", 0.5, "The robot is at a node when it is this close to "
                               "it [m] (on the ground plane; in 3-D with use_height).", read_only=True, limits=(0.01, 10.0))
        self._use_height = declare(
            self, "use_height", False, "Measure the distance to a node in 3-D: true for a robot whose tf "
            "carries the graph's heights (robot_sim, multi-floor worlds); false: on the ground plane (a 2-D "
            "map of one floor, whatever height the graph's nodes have).", read_only=True)
        rate = declare(self, "rate_hz", 10.0, "How often the robot is looked up in tf [Hz].", read_only=True,
                       limits=(0.1, 100.0))
        self._initial_pose_at_start = declare(
            self, "initial_pose_at_start", False, "Publish the start node's pose on initialpose at start "
            "(robot_sim teleports there; AMCL re-localises); false: wait for the robot to be seen at a node.",
            read_only=True)
        self._reset_timeout = declare(self, "reset_timeout_s", 5.0, "A reset fails when the robot is not seen "
                                      "at the node within this time [s].", limits=(0.1, 600.0))
        follow_parameters(self, {"reset_timeout_s": lambda value: setattr(self, "_reset_timeout", value)})
        self._initial_pub = self.create_publisher(PoseWithCovarianceStamped, names.INITIAL_POSE, LATCHED_QOS)
        self._tf = TfLookup(self)
        self._settled = False  # the robot has been seen at self._node_id since the last placement
        self._told = False  # the current placement was published on initialpose
        self._unsettled = "no tf seen yet"  # why the robot does not count as at the placed node
        self._waiting_log_s = -math.inf
        self._start()
        self._told = self._initial_pose_at_start
        if self._told:
            self._tell_localisation()
        self.create_timer(1.0 / rate, self._on_tick)
        self.get_logger().info(
            f"world {self._world_dir}: {len(self._world.graphs)} scans; following {self.map_frame} -> "
            f"{self._base_frame} in tf ({self._tf.backend}), arrival radius {self._radius} m; start node "
            f"{self._graph.scan}/{self._node_id}" + (" (sent on initialpose)" if self._told else ""))

    # -- placement ---------------------------------------------------------------------------------
    def _placed(self) -> None:
        self._settled = False

    def _on_reset(self, request: ResetRobot.Request, response: ResetRobot.Response) -> ResetRobot.Response:
        response = super()._on_reset(request, response)
        if not response.success:
            return response
        self._told = True
        self._tell_localisation()
        deadline = time.monotonic() + self._reset_timeout
        while not self._settled:  # the tf subscriptions have their own callback group: they keep coming
            self._on_tick()
            if self._settled or time.monotonic() > deadline:
                break
            time.sleep(_RESET_POLL_S)
        if not self._settled:
            response.success = False
            response.message = (f"the robot was not seen at {self._node_id} within {self._reset_timeout:.1f} s "
                                f"of the initialpose: {self._unsettled}")
            self.get_logger().error(f"reset: {response.message}")
        return response

    def _tell_localisation(self) -> None:
        msg = PoseWithCovarianceStamped()
        msg.header.stamp, msg.header.frame_id = self.get_clock().now().to_msg(), self.map_frame
        pose = self._pose(self._graph.position(self._node_id), self._heading).pose
        msg.pose.pose = pose
        msg.pose.covariance[0] = msg.pose.covariance[7] = 0.01  # x, y [m^2]
        msg.pose.covariance[35] = 0.01  # yaw [rad^2]
        self._initial_pub.publish(msg)

    def _publish_panorama(self) -> None:
        if self._settled:  # never a node's panorama while the robot has not been seen there
            super()._publish_panorama()

    # -- following the robot -----------------------------------------------------------------------
    def _on_tick(self) -> None:
        try:
            robot = self._tf.lookup(self.map_frame, self._base_frame)
        except LookupError as error:
            self._unsettled = f"no tf {self.map_frame} -> {self._base_frame}: {error}"
            self._log_waiting(f"no tf {self.map_frame} -> {self._base_frame}: {error}")
            return
        position = np.asarray(robot.translation, dtype=float)
        heading = r2r_heading(robot.yaw)
        if not self._settled:
            gap = self._gap(robot.translation, self._node_id)
            turn = abs(math.remainder(heading - self._heading, 2.0 * math.pi))
            if gap <= self._radius and (not self._told or turn <= _YAW_TOLERANCE):
                self._settled = True
                self._arrive(self._node_id, heading, position)
                return
            if self._told:  # a reset or initial pose is under way: wait for it
                self._unsettled = f"robot {gap:.2f} m from it, turned {turn:.2f} rad from the yaw asked for"
                self._log_waiting(f"waiting for the robot to reach {self._node_id}: {self._unsettled}")
                return
        node = self._locate(robot.translation)
        if node and node != self._node_id:
            self._settled = True
            self._arrive(node, heading, position)

    def _locate(self, where: tuple[float, float, float]) -> str:
        """The node the robot is at now ("" when none): the robot's node and its neighbours first."""
        graph = self._graph
        for candidates in ([self._node_id, *graph.neighbors(self._node_id)], graph.nodes):
            gaps = [(self._gap(where, n), n) for n in candidates]
            gap, node = min(gaps)
            if gap <= self._radius:
                return node
        return ""

    def _gap(self, where: tuple[float, float, float], node: str) -> float:
        """How far the robot is from `node` [m], as use_height says."""
        there = tuple(float(v) for v in self._graph.position(node))
        return math.dist(where, there) if self._use_height else planar_distance(where, there)

    def _log_waiting(self, message: str) -> None:
        now = self._now_s()
        if now - self._waiting_log_s >= _WAIT_LOG_S:
            self._waiting_log_s = now
            self.get_logger().warning(message)


def main(args: list[str] | None = None) -> int:
    """Console script `graph_localizer`."""
    return spin_nodes([GraphLocalizer], args)


if __name__ == "__main__":
    raise SystemExit(main())
