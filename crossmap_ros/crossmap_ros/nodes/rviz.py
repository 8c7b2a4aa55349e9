"""Markers for RViz that are not the map itself: the instruction being followed, as text.

Kept out of the navigator so the node only says what to show and where.
"""

from __future__ import annotations

from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker

from crossmap_ros.nodes.common import MAP_FRAME

TEXT_HEIGHT_M = 0.35
TEXT_ABOVE_M = 1.2  # above the robot's node, so the text does not hide the node's sphere
WRAP_CHARS = 48


def instruction_marker(text: str, at: Point, stamp: Time, frame: str = MAP_FRAME) -> Marker:
    """A view-facing text marker with `text` (wrapped) floating above the point `at`."""
    marker = Marker(ns="instruction", id=0, type=Marker.TEXT_VIEW_FACING, action=Marker.ADD,
                    text=_wrap(text), color=ColorRGBA(r=1.0, g=1.0, b=1.0, a=1.0))
    marker.header.stamp, marker.header.frame_id = stamp, frame
    marker.pose.position = Point(x=at.x, y=at.y, z=at.z + TEXT_ABOVE_M)
    marker.pose.orientation.w = 1.0
    marker.scale.z = TEXT_HEIGHT_M
    return marker


def _wrap(text: str) -> str:
    lines: list[str] = []
    for word in text.split():
        if lines and len(lines[-1]) + 1 + len(word) <= WRAP_CHARS:
            lines[-1] += " " + word
        else:
            lines.append(word)
    return "\n".join(lines)
