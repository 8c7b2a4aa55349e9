"""tf on the wire: broadcasting transforms and looking the robot up, with or without tf2_ros.

The message type and QoS are tf2's own (`tf`: keep-last 100, volatile; `tf_static`: transient
local, one message holding every static transform of a publisher), so `tf2_echo`, RViz and Nav2
read what these nodes publish and these nodes read what a real robot publishes. The topic names
are relative (names.TF): in the root namespace they are tf2's `/tf` and `/tf_static`; in a
namespace they are the robot's own, so two robots in one domain do not mix their frames (tf2
tools there need `-r /tf:=tf -r /tf_static:=tf_static`, as in Nav2's multi-robot launches).

Lookups use tf2_ros's Buffer when tf2_ros is importable (a stock Jazzy install), fed from these
subscriptions (tf2_ros's own listener would take the absolute /tf). The Jazzy PyPI wheels carry no
tf2_ros, so elsewhere `frames.FrameTree` answers: the newest transform of each frame, chained.
That is what "where is base_link in map now" needs; a lookup at a past time is not offered here.
"""

from __future__ import annotations

import importlib
import math
import threading
from collections.abc import Iterable
from typing import Any

from geometry_msgs.msg import Pose, PoseStamped, TransformStamped
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from crossmap_ros.nodes import names
from crossmap_ros.nodes.common import StartupError
from crossmap_ros.nodes.frames import FrameTree, Transform, normalized

TF_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100, reliability=ReliabilityPolicy.RELIABLE,
                    durability=DurabilityPolicy.VOLATILE)
TF_STATIC_PUB_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
                               durability=DurabilityPolicy.TRANSIENT_LOCAL)
TF_STATIC_SUB_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100, reliability=ReliabilityPolicy.RELIABLE,
                               durability=DurabilityPolicy.TRANSIENT_LOCAL)


def tf_message_type() -> Any:
    """tf2_msgs/msg/TFMessage, or a StartupError saying how to get it."""
    try:
        return importlib.import_module("tf2_msgs.msg").TFMessage
    except ImportError:
        raise StartupError("tf2_msgs is not importable (the Jazzy PyPI wheels lack it): run "
                           "`bash scripts/setup.sh`, which builds it into the venv, or source a ROS 2 "
                           "Jazzy install") from None


def to_msg(parent: str, child: str, transform: Transform, stamp: Any) -> TransformStamped:
    msg = TransformStamped()
    msg.header.stamp, msg.header.frame_id, msg.child_frame_id = stamp, parent, child
    t, q = msg.transform.translation, msg.transform.rotation
    t.x, t.y, t.z = transform.translation
    q.x, q.y, q.z, q.w = transform.rotation
    return msg


def from_msg(msg: TransformStamped) -> Transform:
    """The transform of a message; ValueError for non-finite values or a zero quaternion."""
    t, q = msg.transform.translation, msg.transform.rotation
    translation = (t.x, t.y, t.z)
    if not all(math.isfinite(v) for v in translation):
        raise ValueError(f"translation {translation} is not finite")
    return Transform(translation, normalized((q.x, q.y, q.z, q.w)))


def pose_msg(frame: str, transform: Transform, stamp: Any) -> PoseStamped:
    """A PoseStamped in `frame` placed and turned as `transform`."""
    msg = PoseStamped(pose=Pose())
    msg.header.stamp, msg.header.frame_id = stamp, frame
    p, q = msg.pose.position, msg.pose.orientation
    p.x, p.y, p.z = transform.translation
    q.x, q.y, q.z, q.w = transform.rotation
    return msg


def pose_transform(msg: Pose) -> Transform:
    """The Pose as a transform; ValueError for non-finite values or a zero quaternion."""
    p, q = msg.position, msg.orientation
    translation = (p.x, p.y, p.z)
    if not all(math.isfinite(v) for v in translation):
        raise ValueError(f"position {translation} is not finite")
    return Transform(translation, normalized((q.x, q.y, q.z, q.w)))


class TfBroadcaster:
    """Publishes moving transforms on /tf and the static ones, all in one latched message, on /tf_static."""

    def __init__(self, node: Node) -> None:
        message = tf_message_type()
        self._node, self._message = node, message
        self._pub = node.create_publisher(message, names.TF, TF_QOS)
        self._static_pub = node.create_publisher(message, names.TF_STATIC, TF_STATIC_PUB_QOS)
        self._static: dict[str, TransformStamped] = {}

    def send(self, transforms: Iterable[tuple[str, str, Transform]]) -> None:
        stamp = self._node.get_clock().now().to_msg()
        self._pub.publish(self._message(transforms=[to_msg(p, c, t, stamp) for p, c, t in transforms]))

    def send_static(self, parent: str, child: str, transform: Transform) -> None:
        self._static[child] = to_msg(parent, child, transform, self._node.get_clock().now().to_msg())
        self._static_pub.publish(self._message(transforms=list(self._static.values())))


class TfLookup:
    """`lookup(target, source)`: the newest target<-source transform, or LookupError with the reason."""

    def __init__(self, node: Node) -> None:
        self._lock = threading.Lock()
        self._node = node
        self._buffer: Any = None
        try:
            import tf2_ros  # a stock Jazzy install

            self._buffer = tf2_ros.Buffer(node=node)
            self.backend = "tf2_ros"
        except ImportError:
            self._tree = FrameTree()
            self.backend = "crossmap frame tree (tf2_ros not importable)"
        message = tf_message_type()
        group = ReentrantCallbackGroup()
        node.create_subscription(message, names.TF, lambda msg: self._on_tf(msg, False), TF_QOS,
                                 callback_group=group)
        node.create_subscription(message, names.TF_STATIC, lambda msg: self._on_tf(msg, True), TF_STATIC_SUB_QOS,
                                 callback_group=group)

    def _on_tf(self, msg: Any, static: bool) -> None:
        for item in msg.transforms:
            try:
                transform = from_msg(item)
                if self._buffer is not None:
                    add = self._buffer.set_transform_static if static else self._buffer.set_transform
                    add(item, "crossmap")
                    continue
                with self._lock:
                    self._tree.set(item.header.frame_id, item.child_frame_id, transform)
            except ValueError as error:
                self._node.get_logger().warning(
                    f"tf {item.header.frame_id!r} -> {item.child_frame_id!r} ignored: {error}",
                    throttle_duration_sec=5.0)

    def lookup(self, target: str, source: str) -> Transform:
        if self._buffer is not None:
            import tf2_ros
            from rclpy.time import Time

            try:
                return from_msg(self._buffer.lookup_transform(target, source, Time()))
            except (tf2_ros.TransformException, ValueError) as error:
                raise LookupError(str(error)) from None
        with self._lock:
            return self._tree.lookup(target, source)
