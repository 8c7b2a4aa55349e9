"""navigator: follows a natural-language instruction with the CrossMap Transformer, one waypoint a step.

Per step: take the panorama of the robot's node, run one NavigationPolicy step on it and the
edges leaving the node, publish the chosen neighbour on /next_waypoint and wait for arrival (a
panorama of that neighbour, confirmed by the map server's edges answer); until STOP, the step
limit, cancel, pre-emption or an error. Instructions come from the FollowInstruction action or
from /nav_instruction.

What it believes: only panoramas of the node it waits for (kept per node, so another node's
panorama hides nothing, and nodes the map server reported are never evicted by made-up ones),
with features within +-feature_limit; arrival only once the map server
says the robot is there. It announces the goal it drives on ~/active_goal, and the map server
takes only that goal's waypoints while it runs.

Where a waypoint_bridge drives the robot (docs/ROBOT.md), its WaypointStatus FAILED for the
waypoint being driven ends the run at once with the bridge's reason. Success is judged from tf
(map_frame <- base_frame): a run succeeds only when the policy chose STOP and the robot, once it
stopped, is within the R2R success radius of that node; result and feedback carry the pose and
the distance driven.

Runs execute one at a time on a worker thread owned by this node (the policy is not thread-safe
and a step blocks on service answers that the executor's threads deliver).

Pre-emption rule: the newest valid instruction wins. A new goal or /nav_instruction message ends
the running one at its next step boundary (a waypoint already sent is driven to its node first),
with reason PREEMPTED; a queued instruction that never started is replaced the same way. Invalid
instructions (empty once whitespace, control and zero-width characters are gone, or with no
word the policy's tokenizer can read) are rejected and pre-empt nothing. Cancel also takes effect at the next step boundary.

Overload is answered: at most MAX_LIVE_GOALS goals are accepted and not yet ended at any time; a
goal past them is REJECTED with a logged reason. A goal's execute callback awaits its result
instead of holding an executor thread, so a burst of goals cannot starve the executor (and leave
requests in the DDS queues until they are dropped unanswered).
"""

from __future__ import annotations

import math
import threading
import time
import uuid
from collections import OrderedDict
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from crossmap_interfaces.action import FollowInstruction
from crossmap_interfaces.msg import Edge, NavigatedPath, Panorama, Waypoint, WaypointStatus
from crossmap_interfaces.srv import GetAdjacentEdges
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Point, PoseStamped
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.action.server import ServerGoalHandle
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.task import Future
from std_msgs.msg import String
from visualization_msgs.msg import Marker

from crossmap_ros.nodes import names
from crossmap_ros.nodes.common import (
    ACTION_QOS,
    COMMAND_QOS,
    DIAGNOSTICS_QOS,
    LATCHED_QOS,
    MAP_FRAME,
    PANORAMA_QOS,
    SERVICE_QOS,
    StartupError,
    declare,
    device_problem,
    follow_parameters,
    frame_parameter,
    precision_problem,
    runtime_problem,
    r2r_heading,
    ros_yaw,
    spin_nodes,
)
from crossmap_ros.eval.success import SUCCESS_DISTANCE
from crossmap_ros.nodes.frames import Transform, planar_distance
from crossmap_ros.nodes.heap import release_freed_memory
from crossmap_ros.nodes.rviz import instruction_marker
from crossmap_ros.nodes.text import LOG_CHARS, MAX_ID_CHARS, cut, for_log, id_problem, read_instruction
from crossmap_ros.nodes.tf import TfLookup, pose_msg
from crossmap_ros.model.contract import MAX_STEPS
from crossmap_ros.world.geometry import NUM_VIEWS

Result = FollowInstruction.Result
_POLL_S = 0.05  # how often a waiting run looks at cancel and pre-emption flags
_CLOSE_S = 1.0  # close() waits this long for the worker before ending its run itself
_PANORAMA_NODES = 64  # panoramas kept at most, one per node
_UNKNOWN_NODES = 8  # of those, of nodes the map server has not reported (see _Panoramas)
_REFRESH_S = 1.0  # how often an idle navigator asks the map server where the robot is
_ANNOUNCE_S = 1.0  # the longest a run waits for the map server to acknowledge its goal id
MAX_LIVE_GOALS = 16  # goals accepted and not yet ended; more are REJECTED "overloaded"
# How long the action server keeps an ended goal's result for a late get_result. rclpy's default,
# 900 s, kept every goal of a quarter hour (about 3.6 KB each: +0.35 MiB per 100 goals in the
# soak); clients ask for the result as soon as the goal is accepted, so a minute is plenty.
_RESULT_KEPT_S = 60
_PLACED_S = 5.0  # after waypoint_bridge's ARRIVED, the longest wait for the map source's panorama
_STILL_S, _STILL_M = 0.15, 0.01  # STOP: the robot stands still once tf moves it at most this far in this time
_ODOMETER_S = 0.1  # how often a run samples the robot's tf pose for the distance driven


MAX_UNKNOWN_SHOWN = 20
"""Unknown words a result, feedback or log names at most, each cut to MAX_UNKNOWN_CHARS."""
MAX_UNKNOWN_CHARS = 40


def _shown(words: tuple[str, ...]) -> list[str]:
    return [word[:MAX_UNKNOWN_CHARS] for word in words[:MAX_UNKNOWN_SHOWN]]


class _RunEnded(Exception):
    """Ends a run early with a result reason and message."""

    def __init__(self, reason: int, message: str) -> None:
        super().__init__(message)
        self.reason = reason
        self.message = message


@dataclass
class _Run:
    """One instruction being (or waiting to be) followed."""

    goal_id: str
    instruction: str
    max_steps: int
    goal_handle: ServerGoalHandle | None = None
    sent_ns: int = 0  # when it was sent (topic: the message's source stamp; goal: accepted), for "newest wins"
    preempted: bool = False
    waiter: Future | None = None  # a goal's execute callback awaits it; set by _finish
    finished: bool = False  # claimed by the first _finish (worker, pre-emption or shutdown)
    result: Any = None
    path: list[str] = field(default_factory=list)
    length: float = 0.0  # metres driven
    start_heading: float = 0.0  # robot heading at the first node [rad]
    unknown_words: tuple[str, ...] = ()  # what the model's lexicon could not place (model/lexicon.py)
    placements: int | None = None  # the map server's placement count when the run began (a reset changes it)
    target: str = ""  # the node of the waypoint being driven to
    arrived: str = ""  # the node of the waypoint being driven once waypoint_bridge reported it ARRIVED
    arrived_s: float = 0.0  # when (monotonic)
    bridged: bool = False  # a waypoint_bridge reported on this run's waypoints
    failure: str = ""  # why waypoint_bridge FAILED the waypoint being driven
    driven: float = 0.0  # metres the robot moved, from tf
    last_xyz: tuple[float, float, float] | None = None  # the odometer's last tf sample

    @property
    def cancel_requested(self) -> bool:
        return self.goal_handle is not None and self.goal_handle.is_cancel_requested


@dataclass
class _Panorama:
    """A valid panorama, numbered in arrival order so a run can tell a new arrival from an old one."""

    count: int
    node_id: str
    heading: float  # R2R convention, as the policy reads it
    features: np.ndarray


@dataclass
class _Panoramas:
    """The latest valid panorama of each node, kept per node so that a panorama of some other node
    (a stray or spoofed publisher) cannot hide the one of the robot's node: a run only reads the
    panorama of the node it waits for.

    Nodes the map server reported in its last edges answer (the robot's node and its neighbours,
    `known`) are never evicted by others; panoramas of any other id are kept apart, at most
    _UNKNOWN_NODES of them (one may be the robot's before the map server has answered), so a flood
    of made-up nodes costs a bounded few and evicts only its own kind.
    """

    count: int = 0
    latest_node: str = ""
    rejection: str = ""  # why the last rejected panorama was rejected
    known: frozenset[str] = frozenset()
    map_node: str = ""  # the robot's node in the map server's last edges answer
    by_node: OrderedDict[str, _Panorama] = field(default_factory=OrderedDict)

    def add(self, node_id: str, heading: float, features: np.ndarray) -> None:
        self.count += 1
        self.latest_node = node_id
        self.by_node.pop(node_id, None)
        self.by_node[node_id] = _Panorama(self.count, node_id, heading, features)
        self._trim()

    def learn(self, node_id: str, neighbours: list[str]) -> None:
        """The map server's view: the robot is at `node_id`, which leads to `neighbours`."""
        self.map_node, self.known = node_id, frozenset([node_id, *neighbours])
        self._trim()

    def _trim(self) -> None:
        unknown = [node for node in self.by_node if node not in self.known]  # oldest first
        for node in unknown[:max(0, len(unknown) - _UNKNOWN_NODES)]:
            del self.by_node[node]
        while len(self.by_node) > _PANORAMA_NODES:  # only a node with that many neighbours
            self.by_node.popitem(last=False)

    def newer(self, node_id: str, than: int) -> _Panorama | None:
        pano = self.by_node.get(node_id)
        return pano if pano is not None and pano.count > than else None

    def newest(self, than: int) -> _Panorama | None:
        """The latest panorama of any node, if it is newer than number `than`."""
        pano = self.by_node.get(self.latest_node) if self.count > than else None
        return pano if pano is not None and pano.count > than else None


class Navigator(Node):
    """CMT instruction follower: action server, instruction topic, waypoint publisher, diagnostics."""

    def __init__(self) -> None:
        super().__init__(names.NAVIGATOR)
        self._checkpoint = declare(self, "checkpoint", "",
                                   "CMT checkpoint directory (config.json + model.safetensors); empty: the shipped model.",
                                   read_only=True)
        self._device = declare(self, "device", "cpu", "Torch device for the policy: cpu, cuda, cuda:1, ...",
                               read_only=True)
        self._precision = declare(
            self, "precision", "auto", "Compute precision of the policy: auto (fp32 on a CPU without bf16 "
            "units; where the hardware has bf16, the faster of the two on a few timed steps), fp32, bf16, "
            "fp16 (CUDA only). The startup log says what was used and why.", read_only=True)
        self._runtime = declare(
            self, "runtime", "auto", "Where the step runs: auto (the faster of torch and ONNX Runtime on a few "
            "timed steps, when onnxruntime is installed and the checkpoint has its step.onnx), torch, onnx. "
            "The startup log says what was used and why.", read_only=True)
        threads = declare(self, "torch_threads", 1, "Torch CPU threads for inference (0: torch's default).",
                          read_only=True, limits=(0, 256))
        self._max_steps = declare(self, "max_steps", MAX_STEPS, "Step limit per instruction when a goal gives 0.",
                                  limits=(1, 1000))
        self._service_timeout = declare(self, "service_timeout_s", 3.0, "Wait for the edges service (and its answer) [s].",
                                        limits=(0.01, 3600.0))
        self._arrival_timeout = declare(self, "arrival_timeout_s", 10.0, "Wait for the panorama of a waypoint's node [s].",
                                        limits=(0.01, 3600.0))
        edges_service = declare(self, "edges_service", names.of_node(names.MAP_SERVER, names.ADJACENT_EDGES),
                                "GetAdjacentEdges service of the map server.", read_only=True)
        panorama_topic = declare(self, "panorama_topic", names.PANORAMA, "Panorama input topic.", read_only=True)
        waypoint_topic = declare(self, "waypoint_topic", names.WAYPOINT, "Waypoint output topic.", read_only=True)
        instruction_topic = declare(self, "instruction_topic", names.INSTRUCTION,
                                    "Instruction input topic (std_msgs/String).", read_only=True)
        self._map_frame = frame_parameter(self, "map_frame", MAP_FRAME, "Global frame of waypoints, poses and "
                                          "paths (REP 105 map).")
        self._base_frame = frame_parameter(self, "base_frame", "base_link", "The robot's body frame: its pose "
                                           "in map_frame, from tf, judges success and measures the distance driven.")
        status_topic = declare(self, "waypoint_status_topic", names.WAYPOINT_STATUS, "WaypointStatus input "
                               "(waypoint_bridge): a FAILED waypoint of the run ends it with the reason.",
                               read_only=True)
        diag_period = declare(self, "diagnostics_period_s", 1.0, "Period of diagnostics messages [s].",
                              limits=(0.01, 3600.0))
        self._feature_limit = declare(
            self, "feature_limit", 1000.0, "Largest magnitude a panorama feature may have; a panorama "
            "with a larger value is rejected as corrupt or spoofed (real features are O(1) to O(10)).",
            read_only=True, limits=(1e-6, 1e30))
        problem = (device_problem(self._device) or precision_problem(self._precision, self._device)
                   or runtime_problem(self._runtime))
        if problem:
            raise StartupError(f"navigator: {problem}")

        self._policy, self._policy_error = self._load_policy(threads)
        self._view_dim = self._policy.config.view_dim if self._policy is not None else None

        group = ReentrantCallbackGroup()
        self._edges = self.create_client(GetAdjacentEdges, edges_service, callback_group=group)
        self._waypoint_pub = self.create_publisher(Waypoint, waypoint_topic, COMMAND_QOS)
        self._path_pub = self.create_publisher(NavigatedPath, names.private(names.NAVIGATED_PATH), LATCHED_QOS)
        self._active_goal_pub = self.create_publisher(String, names.private(names.ACTIVE_GOAL), LATCHED_QOS)
        self._diag_pub = self.create_publisher(DiagnosticArray, names.DIAGNOSTICS, DIAGNOSTICS_QOS)
        self._marker_pub = self.create_publisher(Marker, names.private(names.INSTRUCTION_MARKER), LATCHED_QOS)
        self.create_subscription(Panorama, panorama_topic, self._on_panorama, PANORAMA_QOS, callback_group=group)
        self.create_subscription(String, instruction_topic, self._on_instruction, COMMAND_QOS, callback_group=group)
        self.create_subscription(WaypointStatus, status_topic, self._on_waypoint_status, COMMAND_QOS,
                                 callback_group=group)
        self._tf, self._tf_missing = self._tf_lookup()
        self.create_timer(_ODOMETER_S, self._on_odometer, callback_group=group)
        self._action = ActionServer(
            self, FollowInstruction, names.private(names.FOLLOW_INSTRUCTION), self._execute_goal,
            goal_callback=self._on_goal, cancel_callback=lambda _goal: CancelResponse.ACCEPT,
            handle_accepted_callback=self._on_accepted,
            callback_group=group, feedback_pub_qos_profile=SERVICE_QOS, result_timeout=_RESULT_KEPT_S,
            **ACTION_QOS,
        )
        self._diag_timer = self.create_timer(diag_period, self._on_timer, callback_group=group)
        follow_parameters(self, {
            "max_steps": lambda value: setattr(self, "_max_steps", value),
            "service_timeout_s": lambda value: setattr(self, "_service_timeout", value),
            "arrival_timeout_s": lambda value: setattr(self, "_arrival_timeout", value),
            "diagnostics_period_s": self._set_diagnostics_period,
        })
        self._robot_position = Point()  # of the robot's node, from the last edges answer

        self._lock = threading.Condition()
        self._panos = _Panoramas()
        self._pending: _Run | None = None
        self._active: _Run | None = None
        self._last_outcome = "none yet"
        self._closing = False
        self._newest_ns = 0  # send time of the newest instruction taken (_submit)
        self._goal_stamps: dict[bytes, int] = {}  # accepted goals not yet executing: when accepted
        self._live_goals = 0  # accepted (or being accepted) and not yet ended, at most MAX_LIVE_GOALS
        self._refresh: Any = None  # the idle edges call of _refresh_map_view, and when it was made
        self._refresh_s = -math.inf
        self._map_problem = ""  # why the map source's last edges call failed ("" once one is answered)
        self._action_servers = 1  # servers of our action in the graph (more: another navigator by our name)
        # No goal is active at start: the latched value replaces whatever a navigator killed
        # mid-run left in the map server, so teleoperation works again at once.
        self._active_goal_pub.publish(String(data=""))
        self._worker = threading.Thread(target=self._work, name="navigator-runs", daemon=True)
        self._worker.start()
        if self._policy is not None:
            self.get_logger().info(
                f"policy from {self._checkpoint} on {self._device} (view_dim {self._view_dim}); "
                f"precision {self._policy.precision.used} ({self._policy.precision.reason}); "
                f"step in {self._policy.runtime} ({self._policy.runtime_reason}); "
                f"words: {self._policy.reading_note}; edges via {edges_service}"
            )
            if self._policy.precision.warning:
                self.get_logger().warning(self._policy.precision.warning)

    def _load_policy(self, threads: int) -> tuple[Any, str]:
        """The policy, or None and the reason: the node keeps serving and answers goals with it."""
        try:
            import torch

            from crossmap_ros.model.inference import NavigationPolicy
            from crossmap_ros.model.shipped import default_checkpoint

            if not self._checkpoint:  # empty: the model shipped with the package
                self._checkpoint = str(default_checkpoint())
            if threads > 0:
                torch.set_num_threads(threads)
            policy = NavigationPolicy.from_checkpoint(self._checkpoint, self._device, self._precision, self._runtime)
            return policy, ""
        except Exception as error:  # any unreadable checkpoint: the node serves and says why
            message = f"cannot load checkpoint {self._checkpoint or '(shipped model)'}: {error}"
        self.get_logger().error(message)
        return None, message

    # -- inputs ------------------------------------------------------------------------------------
    def _on_panorama(self, msg: Panorama) -> None:
        reason = self._panorama_problem(msg)
        with self._lock:
            if reason:
                self._panos.rejection = f"panorama of node {for_log(msg.node_id)} rejected: {reason}"
                self.get_logger().error(self._panos.rejection)
                return
            features = np.asarray(msg.features, dtype=np.float32).reshape(NUM_VIEWS, msg.feature_dim)
            self._panos.add(msg.node_id, r2r_heading(msg.robot_yaw), features)
            self._lock.notify_all()

    def _panorama_problem(self, msg: Panorama) -> str:
        problem = id_problem(msg.node_id, "node_id")
        if problem:
            return problem
        if msg.num_views != NUM_VIEWS:
            return f"num_views is {msg.num_views}, expected {NUM_VIEWS}"
        if msg.feature_dim == 0 or len(msg.features) != msg.num_views * msg.feature_dim:
            return (f"{len(msg.features)} feature values do not fill num_views x feature_dim "
                    f"= {msg.num_views} x {msg.feature_dim}")
        if self._view_dim is not None and msg.feature_dim != self._view_dim:
            return f"feature_dim {msg.feature_dim} does not match the policy's view_dim {self._view_dim}"
        if not math.isfinite(msg.robot_yaw):
            return f"robot_yaw is {msg.robot_yaw}"
        features = np.asarray(msg.features, dtype=np.float32)
        if not np.isfinite(features).all():
            return "features contain NaN or inf"
        largest = float(np.abs(features).max())
        if largest > self._feature_limit:
            return f"a feature value of magnitude {largest:.3g} is outside the declared range +-{self._feature_limit:g}"
        return ""

    def _on_instruction(self, msg: String, info: dict[str, Any]) -> None:
        instruction = read_instruction(msg.data)
        refusal = self._refusal(instruction, msg.data)
        if refusal:
            self.get_logger().error(f"/nav_instruction ignored: {refusal}")
            return
        sent = int(info.get("source_timestamp") or time.time_ns())  # the sender's stamp; 0 where rmw has none
        self._submit(_Run(str(uuid.uuid4()), instruction, self._max_steps, sent_ns=sent))

    def _on_accepted(self, goal_handle: ServerGoalHandle) -> None:
        """Stamp an accepted goal before it waits for an executor thread, then execute it."""
        self._goal_stamps[bytes(goal_handle.goal_id.uuid)] = time.time_ns()
        goal_handle.execute()

    def _on_goal(self, goal: FollowInstruction.Goal) -> GoalResponse:
        refusal = self._refusal(read_instruction(goal.instruction), goal.instruction)
        if refusal:
            self.get_logger().error(f"goal rejected: {refusal}")
            return GoalResponse.REJECT
        with self._lock:
            live = self._live_goals
            if live < MAX_LIVE_GOALS:
                self._live_goals += 1  # released when its execute callback returns
                return GoalResponse.ACCEPT
        self.get_logger().error(f"goal rejected: overloaded: {live} goals accepted and not yet ended "
                                f"(at most {MAX_LIVE_GOALS}); send it again later")
        return GoalResponse.REJECT

    def _refusal(self, instruction: str, raw: str) -> str:
        """Why an instruction is refused before it pre-empts anything ("" to accept it).

        Decided from the policy's own tokenizer: text that survives the character rule can still
        leave nothing but [UNK] or nothing at all (nonspacing marks, invisible letters).
        """
        if not instruction:
            return f"{_EMPTY} {for_log(raw)}"
        if self._policy is None:
            return ""  # accepted, and answered with the reason the policy is missing
        try:
            self._policy.tokenizer.subwords(instruction)
        except ValueError as error:
            return f"{str(error).partition(':')[0]}: {for_log(raw)}"  # the reason, then the text cut
        return ""

    async def _execute_goal(self, goal_handle: ServerGoalHandle) -> Any:
        """Queue the goal as a run and await its end (no executor thread is held meanwhile)."""
        request = goal_handle.request
        key = bytes(goal_handle.goal_id.uuid)
        waiter = Future(executor=self.executor)
        waiter.add_done_callback(lambda _f: None)  # a done callback wakes the executor to resume us
        run = _Run(str(uuid.UUID(bytes=key)), read_instruction(request.instruction),
                   int(request.max_steps) or self._max_steps, goal_handle,
                   sent_ns=self._goal_stamps.pop(key, None) or time.time_ns(), waiter=waiter)
        try:
            self._submit(run)
            await waiter  # set by _finish, which close() guarantees for every run
        finally:
            with self._lock:
                self._live_goals -= 1
        result = run.result
        if result.success:
            goal_handle.succeed()
        elif result.reason == Result.REASON_CANCELED and goal_handle.is_cancel_requested:
            goal_handle.canceled()
        else:
            goal_handle.abort()
        return result

    def _submit(self, run: _Run) -> None:
        """Apply the pre-emption rule and hand the run to the worker.

        Newest by send time, not by arrival: topic messages queued behind a later goal (two
        channels, served by several threads) are older than it and end without pre-empting it.
        """
        with self._lock:
            stale = run.sent_ns < self._newest_ns
            if not stale:
                self._newest_ns = run.sent_ns
                replaced, self._pending = self._pending, run
                if self._active is not None:
                    self._active.preempted = True
                self._lock.notify_all()
        if stale:
            self.get_logger().warning(f"[{run.goal_id}] instruction {for_log(run.instruction)} ignored: "
                                      "it was sent before the instruction already taken")
            self._finish(run, Result.REASON_PREEMPTED, "a newer instruction was already taken")
            return
        self.get_logger().info(f"[{run.goal_id}] instruction: {for_log(run.instruction)} (max {run.max_steps} steps)")
        if replaced is not None:
            self._finish(replaced, Result.REASON_PREEMPTED, f"replaced by {run.goal_id} before it started")

    # -- the worker --------------------------------------------------------------------------------
    def _work(self) -> None:
        while True:
            with self._lock:
                self._lock.wait_for(lambda: self._pending is not None or self._closing)
                if self._closing:
                    return
                run, self._pending = self._pending, None
                self._active = run
            try:
                self._publish_active_goal(run.goal_id)
                reason, message = self._navigate(run)
            except _RunEnded as ended:
                reason, message = ended.reason, ended.message
            except Exception as error:  # a policy bug must end the run, not the node
                self.get_logger().error(f"[{run.goal_id}] unexpected error: {error!r}")
                reason, message = Result.REASON_ERROR, f"unexpected error: {error!r}"
            with self._lock:
                self._active = None
            self._finish(run, reason, message)
            self._publish_active_goal("")
            release_freed_memory()  # between runs: no step is waiting on it

    def _publish_active_goal(self, goal_id: str) -> None:
        """Tell the map server whose waypoints to take ("" when idle), and wait until it has heard.

        The map server accepts a waypoint only when it carries the announced goal id, so a third
        party's waypoint cannot steer the robot during a run (map_server._unauthorised).
        """
        self._active_goal_pub.publish(String(data=goal_id))
        self._active_goal_pub.wait_for_all_acked(Duration(seconds=_ANNOUNCE_S))

    def _navigate(self, run: _Run) -> tuple[int, str]:
        """Follow one instruction; returns (reason, message) or raises _RunEnded."""
        from crossmap_ros.model.inference import CandidateEdge

        if self._policy is None:
            raise _RunEnded(Result.REASON_ERROR, self._policy_error)
        info = self._policy.reset(run.instruction)
        run.unknown_words = info.unknown_words
        notes = ""
        if info.unknown_words:
            words = ", ".join(repr(w) for w in _shown(info.unknown_words))
            notes += f" (did not understand {words}: rephrase them)"
            self.get_logger().warning(f"[{run.goal_id}] words not understood: {for_log(words)}; read as "
                                      f"{for_log(info.read_as)}")
        if info.truncated:
            notes += f" (instruction truncated to its first {info.max_subwords} subwords)"
            self.get_logger().warning(f"[{run.goal_id}] instruction longer than {info.max_subwords} subwords: "
                                      "truncated")
        # The map server says where the robot is; the panorama must be of that node (a reset or
        # an arrival may still be in flight, or a stray publisher may have sent another node's).
        start, edges = self._adjacent_edges("", run)
        pano = self._wait_panorama(run, start, 0, time.monotonic() + self._arrival_timeout,
                                   f"no valid panorama of the robot's node {start} within "
                                   f"{self._arrival_timeout:.1f} s")
        run.path, run.start_heading = [pano.node_id], pano.heading
        for step in range(run.max_steps):
            self._check_interrupts(run)
            decision = self._policy.step(pano.features, pano.heading, [
                CandidateEdge(e.target_id, r2r_heading(e.yaw), e.elevation, e.distance) for e in edges])
            probability = decision.probabilities.get(decision.target_id or "STOP", 1.0)
            self._feedback(run, step + 1, pano.node_id, decision.target_id or "", probability,
                           decision.probabilities.get("STOP", 1.0))
            if decision.stop:
                self._wait_stopped(run)
                if decision.forced:
                    return Result.REASON_STEP_LIMIT, f"model limit of {step} actions reached{notes}"
                return Result.REASON_STOPPED, f"stopped at {pano.node_id} after {step} moves{notes}"
            edge = next(e for e in edges if e.target_id == decision.target_id)
            pano, edges = self._drive(run, edge, pano.count)
            run.path.append(edge.target_id)
            run.length += edge.distance
        return Result.REASON_STEP_LIMIT, f"step limit of {run.max_steps} reached{notes}"

    def _check_interrupts(self, run: _Run) -> None:
        if run.cancel_requested:
            raise _RunEnded(Result.REASON_CANCELED, "canceled by the client")
        if run.preempted:
            raise _RunEnded(Result.REASON_PREEMPTED, "pre-empted by a newer instruction")
        if self._closing:
            raise _RunEnded(Result.REASON_ERROR, "navigator shutting down")

    def _drive(self, run: _Run, edge: Edge, since: int) -> tuple[_Panorama, list[Edge]]:
        """Send the waypoint and wait for arrival: (panorama, edges) of the waypoint's node.

        Arrival is a panorama of that node received after the waypoint, confirmed by the map
        server's own answer that the robot is there: a panorama published by anyone else while
        the robot still drives (or after the waypoint was rejected) is ignored. Any other panorama
        since the one of the node being left (number `since`) is checked with the map server too:
        after a reset the run ends at once (_adjacent_edges) instead of waiting out the timeout.
        """
        target = edge.target_id
        with self._lock:
            seen = self._panos.count
            run.target, run.failure, run.arrived = target, "", ""
        others = since  # number of the panorama of the node being left
        self._waypoint_pub.publish(self._waypoint(run, edge))
        deadline = time.monotonic() + self._arrival_timeout
        problem = (f"no panorama from node {target} within {self._arrival_timeout:.1f} s of its waypoint "
                   "(waypoint rejected, or map server down)")
        while True:
            pano = self._wait_panorama(run, target, seen, deadline, problem, interruptible=False, others_after=others)
            node, edges = self._adjacent_edges("", run)
            arrived = pano.node_id == target and pano.count > seen
            if arrived and node == target:
                return pano, edges
            if arrived:
                self.get_logger().warning(f"[{run.goal_id}] panorama of {target} ignored: the map server "
                                          f"has the robot at {node}, not yet at the waypoint")
                seen = pano.count
            others = max(others, pano.count)

    def _wait_panorama(self, run: _Run, node_id: str, after: int, deadline: float, problem: str,
                       interruptible: bool = True, others_after: int | None = None) -> _Panorama:
        """Wait for a panorama of `node_id` newer than number `after` (or, given `others_after`, the
        newest of any node once it is newer than that); while driving (not interruptible), cancel
        and pre-emption wait for the arrival."""
        with self._lock:
            while (pano := self._panos.newer(node_id, after) or
                   (None if others_after is None else self._panos.newest(others_after))) is None:
                if run.failure:  # waypoint_bridge gave up on the waypoint: its reason, not a timeout
                    raise _RunEnded(Result.REASON_ERROR, run.failure)
                if run.arrived == node_id and time.monotonic() - run.arrived_s > _PLACED_S:
                    raise _RunEnded(Result.REASON_ERROR, (
                        f"the robot reached waypoint {node_id} (waypoint_bridge) but the map source did not place "
                        f"it there within {_PLACED_S:.0f} s (it has the robot at "
                        f"{self._panos.map_node or self._panos.latest_node or 'no node'})"))
                if interruptible:
                    self._check_interrupts(run)
                if self._closing:
                    raise _RunEnded(Result.REASON_ERROR, "navigator shutting down")
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    panos = self._panos
                    latest = f" (latest valid panorama: node {panos.latest_node!r})" if panos.count else ""
                    extra = f"; last {panos.rejection}" if panos.rejection else ""
                    raise _RunEnded(Result.REASON_ERROR, problem + latest + extra)
                self._lock.wait(min(remaining, _POLL_S))
            return pano

    def _adjacent_edges(self, node_id: str, run: _Run) -> tuple[str, list[Edge]]:
        """(node, edges leaving it) from the map server, "" meaning the robot's node; _RunEnded(ERROR)
        when the server is down or fails, or when it has placed the robot anew since `run` began
        (a reset: the run's path would no longer be one the robot drove)."""
        name = self._edges.srv_name
        if not self._edges.wait_for_service(timeout_sec=self._service_timeout):
            raise _RunEnded(Result.REASON_ERROR,
                            f"map server not available: {name} did not appear within {self._service_timeout:.1f} s")
        done = threading.Event()
        future = self._edges.call_async(GetAdjacentEdges.Request(node_id=node_id))
        future.add_done_callback(lambda _f: done.set())
        deadline = time.monotonic() + self._service_timeout
        while not done.wait(_POLL_S):
            if self._closing or time.monotonic() > deadline:
                self._edges.remove_pending_request(future)
                if not self._closing:
                    self._map_problem = f"map server did not answer {name} within {self._service_timeout:.1f} s"
                raise _RunEnded(Result.REASON_ERROR, "navigator shutting down" if self._closing else
                                f"map server did not answer {name} within {self._service_timeout:.1f} s")
        response = future.result()
        if not response.success:
            self._map_problem = f"map server: {cut(response.message, LOG_CHARS)}"
            raise _RunEnded(Result.REASON_ERROR, f"map server: {cut(response.message)}")
        self._map_problem = ""
        edges = list(response.edges)
        longest = max([len(response.node_id), *(len(e.target_id) for e in edges)])
        if longest > MAX_ID_CHARS or not response.node_id:
            raise _RunEnded(Result.REASON_ERROR, f"map server answered an empty node id or one of {longest} "
                                                 f"characters (at most {MAX_ID_CHARS})")
        self._robot_position = response.position
        with self._lock:
            self._panos.learn(response.node_id, [e.target_id for e in edges])
        if run.placements is None:
            run.placements = response.placements
        elif response.placements != run.placements:
            raise _RunEnded(Result.REASON_ERROR, f"the robot was reset to {for_log(response.node_id)} during the run "
                                                 "(the map server placed it anew); send the instruction again from there")
        return response.node_id, edges

    # -- the robot's pose and its waypoints ------------------------------------------------------
    def _tf_lookup(self) -> tuple[TfLookup | None, str]:
        """tf for the robot's pose; without tf2_msgs the node still runs on the map source's node positions."""
        try:
            return TfLookup(self), ""
        except StartupError as error:
            self.get_logger().warning(f"robot pose from the map source's node positions only: {error}")
            return None, "tf2_msgs not importable"

    def _robot_pose(self) -> tuple[Transform | None, str]:
        """map_frame <- base_frame from tf, and where it came from (or why it is unknown)."""
        if self._tf is None:
            return None, self._tf_missing
        try:
            return self._tf.lookup(self._map_frame, self._base_frame), f"tf {self._map_frame} -> {self._base_frame}"
        except LookupError as error:
            return None, f"no tf {self._map_frame} -> {self._base_frame}: {cut(str(error))}"

    def _pose_msg(self, pose: Transform | None) -> PoseStamped:
        """The robot's pose as a message; an empty frame_id says it is unknown."""
        return pose_msg(self._map_frame, pose, self.get_clock().now().to_msg()) if pose else PoseStamped()

    @staticmethod
    def _distance_driven(run: _Run) -> float:
        """Metres the robot moved in this run: from tf when it was seen, else the edges' lengths."""
        return run.driven if run.last_xyz is not None else run.length

    def _on_odometer(self) -> None:
        with self._lock:
            run = self._active
        if run is not None:
            self._odometer(run)

    def _odometer(self, run: _Run) -> None:
        """Add up how far the robot's tf pose moved: sampled every _ODOMETER_S while the run is active
        and at every step (a robot that jumps from node to node moves between two samples)."""
        pose, _source = self._robot_pose()
        if pose is None:
            return
        xyz = pose.translation
        with self._lock:
            if run.last_xyz is not None:
                run.driven += math.dist(run.last_xyz, xyz)
            run.last_xyz = xyz

    def _on_waypoint_status(self, msg: WaypointStatus) -> None:
        """waypoint_bridge's word on the waypoint being driven: a failure ends the run with its reason."""
        with self._lock:
            run = self._active
            if run is None or msg.goal_id != run.goal_id or msg.node_id != run.target:
                return
            run.bridged = True
            if msg.status == WaypointStatus.ARRIVED:
                run.arrived, run.arrived_s = msg.node_id, time.monotonic()
            elif msg.status == WaypointStatus.FAILED:
                run.failure = cut(msg.message) or f"waypoint {for_log(msg.node_id)} failed"
            self._lock.notify_all()

    def _wait_stopped(self, run: _Run) -> None:
        """On STOP, wait (up to the arrival timeout) until waypoint_bridge says the robot reached the
        last waypoint, then until tf shows it standing still, so success is judged where the robot
        stopped, not where it entered the node or where a lagging tf still has it."""
        deadline = time.monotonic() + self._arrival_timeout
        with self._lock:
            while run.bridged and run.target and run.arrived != run.target and not run.failure:
                remaining = deadline - time.monotonic()
                if remaining <= 0 or self._closing:
                    return
                self._lock.wait(min(remaining, _POLL_S))
        previous, _source = self._robot_pose()
        node = self._robot_position  # of the node the policy stopped at (the last edges answer)
        if previous is not None and math.dist(previous.translation, (node.x, node.y, node.z)) <= _STILL_M:
            return  # on the node's point already: a robot that drove there has stopped (no wait per run)
        while previous is not None and time.monotonic() < deadline and not self._closing:
            time.sleep(_STILL_S)
            pose, _source = self._robot_pose()
            if pose is None or math.dist(pose.translation, previous.translation) <= _STILL_M:
                return
            previous = pose

    def _judged(self, run: _Run, reason: int, message: str) -> Any:
        """The run's result: success only when the policy chose STOP and the robot stopped within
        SUCCESS_DISTANCE of that node (by tf; by the map source's node position where tf is missing)."""
        stop_node = run.path[-1] if run.path else ""
        if stop_node:
            self._odometer(run)
        pose, source = self._robot_pose()
        node = self._robot_position  # of path[-1]: the last edges answer was the robot's node
        if pose is None and stop_node:
            source = f"the map source's position of {stop_node} ({source})"
            pose = Transform((node.x, node.y, node.z))
        gap = planar_distance(pose.translation, (node.x, node.y, node.z)) if pose is not None and stop_node else -1.0
        at_node = 0.0 <= gap < SUCCESS_DISTANCE
        success = reason == Result.REASON_STOPPED and at_node
        if reason == Result.REASON_STOPPED:
            verdict = "within" if at_node else "outside"
            message += (f"; robot {gap:.2f} m from {stop_node}, {verdict} the {SUCCESS_DISTANCE:g} m success radius "
                        f"(pose from {source})" if gap >= 0 else f"; robot pose unknown ({source}): not a success")
        return Result(success=success, reason=reason, message=message, path=list(run.path), path_length=run.length,
                      unknown_words=_shown(run.unknown_words), stop_node_id=stop_node,
                      final_pose=self._pose_msg(pose), distance_to_stop_node=gap, success_radius=SUCCESS_DISTANCE,
                      robot_at_stop_node=at_node, distance_driven=self._distance_driven(run), pose_source=source)

    # -- outputs -----------------------------------------------------------------------------------
    def _waypoint(self, run: _Run, edge: Edge) -> Waypoint:
        msg = Waypoint(node_id=edge.target_id, position=edge.target_position, goal_id=run.goal_id, yaw=edge.yaw)
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.header.frame_id = self._map_frame
        return msg

    def _feedback(self, run: _Run, step: int, current: str, nxt: str, probability: float, stop: float) -> None:
        self.get_logger().info(f"[{run.goal_id}] step {step}: at {current} -> {nxt or 'STOP'} (p={probability:.2f})")
        self._marker_pub.publish(instruction_marker(run.instruction, self._robot_position,
                                                    self.get_clock().now().to_msg(), self._map_frame))
        self._odometer(run)
        if run.goal_handle is not None:
            pose, _source = self._robot_pose()
            run.goal_handle.publish_feedback(FollowInstruction.Feedback(
                step=step, current_node_id=current, next_node_id=nxt,
                probability=float(probability), stop_probability=float(stop),
                unknown_words=_shown(run.unknown_words), robot_pose=self._pose_msg(pose),
                distance_driven=self._distance_driven(run)))

    def _finish(self, run: _Run, reason: int, message: str) -> None:
        """Record the result, publish the path latched, log, and release a waiting goal (once).

        The goal is released whatever happens to the publishing: a goal left waiting would
        never get its result.
        """
        with self._lock:
            if run.finished:
                return
            run.finished = True
        try:
            result = self._judged(run, reason, message)
        except Exception as error:  # a goal left waiting would never get its result
            result = Result(success=False, reason=reason, message=f"{message}; not judged: {error!r}",
                            path=list(run.path), path_length=run.length, unknown_words=_shown(run.unknown_words))
        run.result = result
        try:
            self._publish_outcome(run, reason, result.message, result)
        finally:
            if run.waiter is not None:
                run.waiter.set_result(None)

    def _publish_outcome(self, run: _Run, reason: int, message: str, result: Any) -> None:
        """Path (latched), log line and diagnostics of a run that just ended."""
        if run.path:
            msg = NavigatedPath(goal_id=run.goal_id, instruction=run.instruction, path=list(run.path),
                                start_yaw=ros_yaw(run.start_heading), reason=reason, success=result.success)
            msg.header.stamp = self.get_clock().now().to_msg()
            msg.header.frame_id = self._map_frame
            self._path_pub.publish(msg)
        summary = f"[{run.goal_id}] ended ({_REASONS[reason]}): {message}; path {' -> '.join(run.path) or '-'}"
        if reason == Result.REASON_ERROR:
            self.get_logger().error(summary)
        else:
            self.get_logger().info(summary)
        self._last_outcome = f"{run.goal_id}: {_REASONS[reason]}: {message}"
        self._publish_diagnostics()

    def _set_diagnostics_period(self, period_s: float) -> None:
        """A new period starts now: rcl alone would wait out the old one first (up to an hour)."""
        self._diag_timer.timer_period_ns = round(period_s * 1e9)
        self._diag_timer.reset()

    def _on_timer(self) -> None:
        self._refresh_map_view()
        self._watch_action_servers()
        self._publish_diagnostics()

    def _watch_action_servers(self) -> None:
        """Say loudly when another node serves this navigator's action (two navigators by one name,
        e.g. `ros2 run ... navigator` beside a launch or bringup that has its own): goals would go
        to either. Not refused at start: a navigator restarted after a crash still sees the dead
        one's server until its DDS lease ends, and a respawned robot must come up."""
        servers = self.count_services(f"{names.private(names.FOLLOW_INSTRUCTION)}/_action/send_goal")
        previous, self._action_servers = self._action_servers, servers
        if servers > 1 and servers != previous:
            self.get_logger().error(self._duplicate_message())
        elif servers <= 1 < previous:
            self.get_logger().info(f"{self._action_name()} has one action server again (this navigator)")

    def _action_name(self) -> str:
        return self.resolve_topic_name(names.private(names.FOLLOW_INSTRUCTION), only_expand=True)

    def _duplicate_message(self) -> str:
        return (f"{self._action_servers} action servers on {self._action_name()}: another navigator runs "
                "under this name and goals go to either; stop one, or start it in another namespace "
                "(-r __ns:=/robot2). (A killed one stays in the graph until its DDS lease ends.)")

    def _refresh_map_view(self) -> None:
        """While idle, ask the map server where the robot is (at most once a _REFRESH_S, one call at
        a time), so the panorama of the robot's node is protected before the first run and after
        teleoperation or a reset too."""
        now = time.monotonic()
        with self._lock:
            if self._active is not None or self._pending is not None or now - self._refresh_s < _REFRESH_S:
                return
            previous, self._refresh_s = self._refresh, now
        if previous is not None and not previous.done():  # unanswered for a whole period: give up on it
            self._edges.remove_pending_request(previous)
            self._map_problem = f"map server did not answer {self._edges.srv_name} within {_REFRESH_S:.1f} s"
        if self._edges.service_is_ready():
            future = self._edges.call_async(GetAdjacentEdges.Request(node_id=""))
            with self._lock:
                self._refresh = future
            future.add_done_callback(self._on_map_view)

    def _on_map_view(self, future: Any) -> None:
        if future.cancelled() or future.exception() is not None:
            return
        response = future.result()
        ids = [response.node_id, *(e.target_id for e in response.edges)]
        if not response.success or not response.node_id or max(len(i) for i in ids) > MAX_ID_CHARS:
            self._map_problem = (f"map server: {cut(response.message, LOG_CHARS)}" if not response.success else
                                 "map server answered an empty or overlong node id")
            return
        self._map_problem = ""
        with self._lock:
            if self._active is None and self._pending is None:  # a run's own answers are newer
                self._panos.learn(response.node_id, ids[1:])

    def _publish_diagnostics(self) -> None:
        with self._lock:
            active, panos = self._active, self._panos
        map_ready = self._edges.service_is_ready()
        if self._policy is None:
            level, message = DiagnosticStatus.ERROR, self._policy_error
        elif self._action_servers > 1:
            level, message = DiagnosticStatus.ERROR, self._duplicate_message()
        elif not map_ready:  # no goal can run: each would end "map server not available"
            level, message = DiagnosticStatus.ERROR, f"map server not available: no server on {self._edges.srv_name}"
        elif self._map_problem:
            level, message = DiagnosticStatus.WARN, self._map_problem
        elif panos.rejection and panos.count == 0:
            level, message = DiagnosticStatus.WARN, panos.rejection
        elif active is not None:
            level, message = DiagnosticStatus.OK, f"navigating {active.goal_id}"
        else:
            level, message = DiagnosticStatus.OK, "idle"
        values = {
            "checkpoint": self._checkpoint, "device": self._device,
            "instruction": for_log(active.instruction) if active else "",
            "steps": str(max(0, len(active.path) - 1)) if active else "0",
            "robot_node": panos.latest_node, "map_robot_node": panos.map_node, "last_outcome": self._last_outcome,
            "map_server": "available" if map_ready else "not available",
            "last_panorama_rejection": panos.rejection, "action_servers": str(self._action_servers),
        }
        status = DiagnosticStatus(level=level, name="crossmap: navigator", message=message,
                                  hardware_id=self.get_fully_qualified_name(),
                                  values=[KeyValue(key=k, value=v) for k, v in values.items()])
        array_msg = DiagnosticArray(status=[status])
        array_msg.header.stamp = self.get_clock().now().to_msg()
        self._diag_pub.publish(array_msg)

    def close(self) -> None:
        """End every run with reason ERROR "navigator shutting down", within about a second.

        The worker ends a run in progress at its next check (every _POLL_S, even while driving);
        one stuck in a policy step is ended here instead, so that its goal still gets a result.
        """
        with self._lock:
            self._closing = True
            pending, self._pending = self._pending, None
            self._lock.notify_all()
        if pending is not None:
            self._finish(pending, Result.REASON_ERROR, "navigator shutting down")
        self._worker.join(timeout=_CLOSE_S)
        with self._lock:
            active = self._active
        if active is not None:
            self._finish(active, Result.REASON_ERROR, "navigator shutting down")

    def destroy_node(self) -> None:
        """Destroy the action server first: rclpy's destroy_node leaves waitables alone, and the
        server's handle keeps the node alive in the DDS graph (a stopped navigator then still showed
        as a second server of its action until its lease ended, about 20 s)."""
        self._action.destroy()
        super().destroy_node()


_REASONS = {Result.REASON_STOPPED: "stopped", Result.REASON_STEP_LIMIT: "step limit",
            Result.REASON_CANCELED: "canceled", Result.REASON_PREEMPTED: "pre-empted",
            Result.REASON_ERROR: "error"}


_EMPTY = "empty instruction (nothing but whitespace, control or zero-width characters):"


def main(args: list[str] | None = None) -> int:
    """Console script `navigator`."""
    return spin_nodes([Navigator], args)


if __name__ == "__main__":
    raise SystemExit(main())
