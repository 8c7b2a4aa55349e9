"""Rigid transforms, yaw quaternions and a latest-transform frame tree, without rclpy.

The waypoint bridge, the kinematic simulator and the map sources turn graph nodes into poses and
look the robot up in `map`; this is the arithmetic they share, kept free of ROS types so it can be
tested on its own. `FrameTree` is the fallback behind `nodes/tf.py` where tf2_ros is not
installed (the Jazzy PyPI wheels carry no tf2_ros): it keeps the newest transform of each child
frame and chains them, which is all a robot pose lookup needs; tf2's time-travel and
interpolation are not reproduced.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

Vector = tuple[float, float, float]
Quaternion = tuple[float, float, float, float]  # x, y, z, w (geometry_msgs order)


def yaw_quaternion(yaw: float) -> Quaternion:
    """The rotation by `yaw` [rad] about +z (REP 103: counter-clockwise seen from above)."""
    return (0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0))


def quaternion_yaw(q: Quaternion) -> float:
    """The yaw [rad, (-pi, pi]] of a rotation: the heading of its +x axis projected on the ground."""
    x, y, z, w = q
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def _multiply(a: Quaternion, b: Quaternion) -> Quaternion:
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return (aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz)


def _rotate(q: Quaternion, v: Vector) -> Vector:
    x, y, z, _w = _multiply(_multiply(q, (v[0], v[1], v[2], 0.0)), (-q[0], -q[1], -q[2], q[3]))
    return (x, y, z)


def normalized(q: Quaternion) -> Quaternion:
    """`q` scaled to unit length; ValueError for a zero or non-finite quaternion (a corrupt message)."""
    norm = math.sqrt(sum(c * c for c in q))
    if not math.isfinite(norm) or norm < 1e-9:
        raise ValueError(f"quaternion {q} has no direction (norm {norm})")
    return (q[0] / norm, q[1] / norm, q[2] / norm, q[3] / norm)


@dataclass(frozen=True)
class Transform:
    """A rigid transform: maps coordinates in the child frame to the parent frame (tf's convention)."""

    translation: Vector = (0.0, 0.0, 0.0)
    rotation: Quaternion = (0.0, 0.0, 0.0, 1.0)

    def __mul__(self, other: Transform) -> Transform:
        """parent<-child composed with child<-grandchild gives parent<-grandchild."""
        moved = _rotate(self.rotation, other.translation)
        return Transform(tuple(a + b for a, b in zip(self.translation, moved)),  # type: ignore[arg-type]
                         _multiply(self.rotation, other.rotation))

    def inverse(self) -> Transform:
        conjugate = (-self.rotation[0], -self.rotation[1], -self.rotation[2], self.rotation[3])
        back = _rotate(conjugate, self.translation)
        return Transform((-back[0], -back[1], -back[2]), conjugate)

    @property
    def yaw(self) -> float:
        return quaternion_yaw(self.rotation)

    @staticmethod
    def planar(x: float, y: float, z: float, yaw: float) -> Transform:
        return Transform((x, y, z), yaw_quaternion(yaw))


def planar_distance(a: Vector, b: Vector) -> float:
    """Distance on the ground plane [m]: what a 2-D navigation stack (Nav2's goal checker) measures."""
    return math.hypot(a[0] - b[0], a[1] - b[1])


class FrameTree:
    """The newest transform of every child frame, and lookups along the chain of parents.

    A frame has one parent (tf's tree rule); a newer transform of a child replaces the older one,
    a new parent included. `lookup(target, source)` answers target<-source through their common
    ancestor, or raises LookupError saying which link is missing.
    """

    def __init__(self) -> None:
        self._parent: dict[str, tuple[str, Transform]] = {}

    def set(self, parent: str, child: str, transform: Transform) -> None:
        if not parent or not child or parent == child:
            raise ValueError(f"transform {parent!r} -> {child!r}: frames must be two different non-empty ids")
        self._parent[child] = (parent, transform)

    def frames(self) -> set[str]:
        return set(self._parent) | {parent for parent, _ in self._parent.values()}

    def _to_root(self, frame: str) -> tuple[list[str], Transform]:
        """The frames from `frame` up to its root, and root<-frame."""
        chain, transform = [frame], Transform()
        while frame in self._parent:
            frame, link = self._parent[frame]
            if frame in chain:
                raise LookupError(f"tf has a loop through {frame!r}")
            chain.append(frame)
            transform = link * transform
        return chain, transform

    def lookup(self, target: str, source: str) -> Transform:
        """target<-source (the pose of `source` in `target`)."""
        known = self.frames()
        for frame in (target, source):
            if frame not in known:
                raise LookupError(f"frame {frame!r} has not been published"
                                  + (f" (known frames: {', '.join(sorted(known))})" if known else " (no tf yet)"))
        source_chain, root_source = self._to_root(source)
        target_chain, root_target = self._to_root(target)
        if source_chain[-1] != target_chain[-1]:
            raise LookupError(f"{source!r} and {target!r} are not connected: their tf trees end at "
                              f"{source_chain[-1]!r} and {target_chain[-1]!r}")
        return root_target.inverse() * root_source
