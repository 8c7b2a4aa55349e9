"""CrossMapClient: the stack from Python, one blocking verb per thing a user wants (demo, bench, tests).

Modelled on nav2_simple_commander: the client owns a node on its own rclpy context and spins it in
a background thread, so any number of clients coexist with other rclpy users in one process.
Every call waits for its server first and resends when an answer is lost to late discovery.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Sequence
from typing import Any

import rclpy
from crossmap_interfaces.action import FollowInstruction
from crossmap_interfaces.msg import NavigatedPath, Panorama, Waypoint
from crossmap_interfaces.srv import DescribePath, GetAdjacentEdges, ResetRobot
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.action import ActionClient
from rclpy.executors import SingleThreadedExecutor
from rclpy.task import Future
from std_msgs.msg import String

from crossmap_ros.nodes import names
from crossmap_ros.nodes.dds import apply_network_default
from crossmap_ros.nodes.frames import Transform
from crossmap_ros.nodes.tf import TfLookup
from crossmap_ros.nodes.common import (
    ACTION_QOS,
    COMMAND_QOS,
    DIAGNOSTICS_QOS,
    LATCHED_QOS,
    PANORAMA_QOS,
    SERVICE_QOS,
)

Feedback = FollowInstruction.Feedback
FeedbackCallback = Callable[[Feedback], None]


class ServerUnavailable(TimeoutError):
    """A service or action server did not appear (or answer) in time."""


class CrossMapClient:
    """Talk to topo_map_server, navigator and speaker (relative names resolve in `namespace`)."""

    def __init__(self, name: str = "crossmap_client", map_server: str = names.MAP_SERVER,
                 navigator: str = names.NAVIGATOR, describe_service: str = names.DESCRIBE_PATH,
                 panorama_topic: str = names.PANORAMA, waypoint_topic: str = names.WAYPOINT,
                 instruction_topic: str = names.INSTRUCTION, namespace: str = "") -> None:
        apply_network_default()  # loopback-only DDS unless the operator opened it (nodes/dds.py)
        self._context = rclpy.Context()
        rclpy.init(context=self._context)
        self.node = rclpy.create_node(name, namespace=namespace, context=self._context)
        self._edges = self.node.create_client(GetAdjacentEdges, names.of_node(map_server, names.ADJACENT_EDGES),
                                              qos_profile=SERVICE_QOS)
        self._reset = self.node.create_client(ResetRobot, names.of_node(map_server, names.RESET),
                                              qos_profile=SERVICE_QOS)
        self._describe = self.node.create_client(DescribePath, describe_service, qos_profile=SERVICE_QOS)
        self._follow = ActionClient(self.node, FollowInstruction, names.of_node(navigator, names.FOLLOW_INSTRUCTION),
                                    feedback_sub_qos_profile=SERVICE_QOS, **ACTION_QOS)
        self._instruction_pub = self.node.create_publisher(String, instruction_topic, COMMAND_QOS)
        self._waypoint_pub = self.node.create_publisher(Waypoint, waypoint_topic, COMMAND_QOS)
        self._panorama_pub = self.node.create_publisher(Panorama, panorama_topic, PANORAMA_QOS)
        self._lock = threading.Condition()
        self.panoramas: list[Panorama] = []
        self.waypoints: list[Waypoint] = []
        self.paths: list[NavigatedPath] = []
        self.diagnostics: list[DiagnosticStatus] = []
        self._navigator_name = self.node.resolve_topic_name(navigator)
        self.node.create_subscription(Panorama, panorama_topic, self._keep(self.panoramas), PANORAMA_QOS)
        self.node.create_subscription(Waypoint, waypoint_topic, self._keep(self.waypoints), COMMAND_QOS)
        self.node.create_subscription(NavigatedPath, names.of_node(navigator, names.NAVIGATED_PATH),
                                      self._keep(self.paths), LATCHED_QOS)
        self.node.create_subscription(DiagnosticArray, names.DIAGNOSTICS, self._on_diagnostics, DIAGNOSTICS_QOS)
        self._tf: TfLookup | None = None  # made on the first robot_pose()
        self._executor = SingleThreadedExecutor(context=self._context)
        self._executor.add_node(self.node)
        self._spinner = threading.Thread(target=self._spin, name=f"{name}-spin", daemon=True)
        self._spinner.start()

    # -- verbs -------------------------------------------------------------------------------------
    def wait_until_ready(self, timeout_s: float = 30.0, speaker: bool = True) -> None:
        """Block until map server, navigator (and speaker) serve; ServerUnavailable names the missing one."""
        deadline = time.monotonic() + timeout_s
        waits: list[tuple[str, Callable[[float], bool]]] = [
            ("map_server edges service", self._edges.wait_for_service),
            ("map_server reset service", self._reset.wait_for_service),
            ("navigator action server", self._follow.wait_for_server),
        ]
        if speaker:
            waits.append(("speaker describe_path service", self._describe.wait_for_service))
        for what, wait in waits:
            if not wait(max(0.0, deadline - time.monotonic())):
                raise ServerUnavailable(f"{what} not available after {timeout_s:.0f} s")

    def reset_robot(self, node_id: str = "", scan: str = "", yaw: float = 0.0,
                    timeout_s: float = 10.0) -> ResetRobot.Response:
        """Teleport the simulated robot (topo_map_server) to `scan`/`node_id`, facing `yaw` (REP 103)."""
        return self._call(self._reset, ResetRobot.Request(scan=scan, node_id=node_id, yaw=yaw), timeout_s)

    def adjacent_edges(self, node_id: str = "", timeout_s: float = 10.0) -> GetAdjacentEdges.Response:
        """Edges leaving `node_id` (empty: the robot's node)."""
        return self._call(self._edges, GetAdjacentEdges.Request(node_id=node_id), timeout_s)

    def describe_path(self, path: Sequence[str] = (), timeout_s: float = 30.0) -> DescribePath.Response:
        """The speaker's instruction for `path` (empty: the last navigated path)."""
        return self._call(self._describe, DescribePath.Request(path=list(path)), timeout_s)

    def send_goal(self, instruction: str, max_steps: int = 0,
                  on_feedback: FeedbackCallback | None = None, timeout_s: float = 30.0) -> Any:
        """Send a FollowInstruction goal; returns the goal handle (check `.accepted`)."""
        _refuse_nul(instruction)
        if not self._follow.wait_for_server(timeout_sec=timeout_s):
            raise ServerUnavailable(f"navigator action server not available after {timeout_s:.0f} s")
        callback = (lambda msg: on_feedback(msg.feedback)) if on_feedback else None
        goal = FollowInstruction.Goal(instruction=instruction, max_steps=max_steps)
        deadline = time.monotonic() + timeout_s
        while True:  # resend: a goal sent while the server's answer path is still being discovered is lost
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise ServerUnavailable(f"navigator did not answer the goal within {timeout_s:.0f} s")
            try:
                return self._wait(self._follow.send_goal_async(goal, feedback_callback=callback),
                                  min(remaining, 5.0))
            except ServerUnavailable:
                continue

    def result(self, goal_handle: Any, timeout_s: float = 120.0) -> FollowInstruction.Result:
        """Wait for a goal's result."""
        return self._wait(goal_handle.get_result_async(), timeout_s).result

    def follow(self, instruction: str, max_steps: int = 0, on_feedback: FeedbackCallback | None = None,
               timeout_s: float = 120.0) -> FollowInstruction.Result | None:
        """Navigate by `instruction` until it ends; None when the navigator rejected the goal."""
        handle = self.send_goal(instruction, max_steps, on_feedback)
        return self.result(handle, timeout_s) if handle.accepted else None

    def cancel(self, goal_handle: Any, timeout_s: float = 10.0) -> Any:
        """Request cancellation of a goal; returns the cancel response."""
        return self._wait(goal_handle.cancel_goal_async(), timeout_s)

    def publish_instruction(self, text: str, timeout_s: float = 10.0) -> None:
        """Send an instruction on /nav_instruction (the action-less interface)."""
        _refuse_nul(text)
        self._publish(self._instruction_pub, String(data=text), timeout_s)

    def publish_waypoint(self, node_id: str, timeout_s: float = 10.0) -> None:
        """Command the map server directly (tests, teleoperation)."""
        self._publish(self._waypoint_pub, Waypoint(node_id=node_id), timeout_s)

    def publish_panorama(self, msg: Panorama, timeout_s: float = 10.0) -> None:
        """Publish a panorama as if from the map server (tests of the navigator's checks)."""
        self._publish(self._panorama_pub, msg, timeout_s)

    def wait_for(self, predicate: Callable[[], bool], timeout_s: float = 10.0) -> bool:
        """Wait until `predicate()` (checked whenever a message arrives) holds, or time out."""
        with self._lock:
            return self._lock.wait_for(predicate, timeout=timeout_s)

    def robot_pose(self, frame: str = "map", base_frame: str = "base_link") -> Transform:
        """The robot's newest pose `frame` <- `base_frame` from tf; LookupError saying what is missing."""
        with self._lock:
            if self._tf is None:
                self._tf = TfLookup(self.node)
        return self._tf.lookup(frame, base_frame)

    def navigator_value(self, key: str) -> str | None:
        """A value from the navigator's latest diagnostics status (None before the first one)."""
        with self._lock:
            for status in reversed(self.diagnostics):
                if status.hardware_id == self._navigator_name:
                    return next((kv.value for kv in status.values if kv.key == key), None)
        return None

    def close(self) -> None:
        """Stop spinning and release the node and context."""
        self._executor.shutdown(timeout_sec=2.0)
        self._follow.destroy()  # else its handle keeps the node in the DDS graph (destroy_node skips it)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self._context)
        self._spinner.join(timeout=2.0)

    def __enter__(self) -> CrossMapClient:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- plumbing ----------------------------------------------------------------------------------
    def _spin(self) -> None:
        try:
            self._executor.spin()
        except Exception:  # the context was shut down under the executor by close()
            if self._context.ok():
                raise

    def _keep(self, store: list) -> Callable[[Any], None]:
        def callback(msg: Any) -> None:
            with self._lock:
                store.append(msg)
                self._lock.notify_all()
        return callback

    @staticmethod
    def _publish(publisher: Any, msg: Any, timeout_s: float) -> None:
        """Publish once a subscriber is matched: a volatile message sent before discovery is lost."""
        deadline = time.monotonic() + timeout_s
        while publisher.get_subscription_count() == 0:
            if time.monotonic() > deadline:
                raise ServerUnavailable(f"no subscriber on {publisher.topic_name} after {timeout_s:.0f} s")
            time.sleep(0.02)
        publisher.publish(msg)

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        with self._lock:
            self.diagnostics.extend(msg.status)
            del self.diagnostics[:-100]
            self._lock.notify_all()

    def _call(self, client: Any, request: Any, timeout_s: float) -> Any:
        """Call a service, waiting for it and resending if an answer is lost to discovery."""
        deadline = time.monotonic() + timeout_s
        if not client.wait_for_service(timeout_sec=timeout_s):
            raise ServerUnavailable(f"service {client.srv_name} not available after {timeout_s:.0f} s")
        while True:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise ServerUnavailable(f"service {client.srv_name} did not answer in {timeout_s:.0f} s")
            future = client.call_async(request)
            try:
                return self._wait(future, min(remaining, max(2.0, timeout_s / 3)))
            except ServerUnavailable:
                client.remove_pending_request(future)

    @staticmethod
    def _wait(future: Future, timeout_s: float) -> Any:
        done = threading.Event()
        future.add_done_callback(lambda _f: done.set())
        if not done.wait(timeout_s):
            raise ServerUnavailable(f"no answer within {timeout_s:.1f} s")
        return future.result()


def _refuse_nul(text: str) -> None:
    """ValueError for a NUL character: a ROS string ends there, so the rest would be cut silently."""
    index = text.find("\0")
    if index >= 0:
        raise ValueError(f"instruction contains a NUL character at index {index}: ROS strings end at "
                         "NUL, so everything after it would be lost; remove it")
