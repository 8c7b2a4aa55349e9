"""What each viewpoint of a procedural world lies in and sees, read from houses/<scan>.json.

The speaker metrics need them to tell whether a room an instruction names is one the path visits,
and whether the object it stops by is one the goal sees. Only procedural worlds have houses/;
real Matterport worlds give empty mappings.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from crossmap_ros.world.procedural.instructions import GOAL_RADIUS
from crossmap_ros.world.procedural.visibility import clear


def node_room_types(world_dir: str | Path) -> dict[str, dict[str, str]]:
    """{scan: {viewpoint id: room type}} for every house record of the world ({} if none)."""
    out: dict[str, dict[str, str]] = {}
    for record in _records(world_dir):
        types = {room["id"]: room["type"] for room in record["rooms"]}
        out[record["scan"]] = {vp["image_id"]: types[vp["room"]] for vp in record["viewpoints"]}
    return out


def _records(world_dir: str | Path) -> list[dict[str, Any]]:
    return [json.loads(path.read_text()) for path in sorted((Path(world_dir) / "houses").glob("*.json"))]


def visible_object_categories(world_dir: str | Path, graphs: Mapping[str, Any],
                              radius: float = GOAL_RADIUS) -> dict[str, dict[str, frozenset[str]]]:
    """{scan: {viewpoint id: categories of the objects within `radius` (horizontal) in line of
    sight}}: what the instruction generator may stop a path by (House.visible_objects, GOAL_RADIUS),
    from the house record's walls and objects and the viewpoint positions of `graphs` (NavGraph)."""
    out: dict[str, dict[str, frozenset[str]]] = {}
    for record in _records(world_dir):
        graph = graphs.get(record["scan"])
        if graph is None:
            continue
        seen: dict[str, frozenset[str]] = {}
        floors = {vp["floor"] for vp in record["viewpoints"]}
        objects_on = {f: [o for o in record["objects"] if o["floor"] == f] for f in floors}
        walls_on = {f: np.array([[*w["a"], *w["b"]] for w in record["walls"] if w["floor"] == f]).reshape(-1, 4)
                    for f in floors}
        for vp in record["viewpoints"]:
            objects, walls = objects_on[vp["floor"]], walls_on[vp["floor"]]
            here = graph.position(vp["image_id"])[:2]
            ends = np.array([o["position"][:2] for o in objects]).reshape(-1, 2)
            near = np.linalg.norm(ends - here, axis=1) <= radius
            visible = clear(np.repeat([here], len(objects), axis=0), ends, walls) & near
            seen[vp["image_id"]] = frozenset(o["category"] for o, ok in zip(objects, visible) if ok)
        out[record["scan"]] = seen
    return out


@dataclass(frozen=True)
class NodeFacts:
    """Room type and visible object categories of every viewpoint (empty for real worlds)."""

    rooms: Mapping[str, Mapping[str, str]]
    seen: Mapping[str, Mapping[str, frozenset[str]]]

    @classmethod
    def load(cls, world_dir: str | Path, graphs: Mapping[str, Any]) -> NodeFacts:
        return cls(node_room_types(world_dir), visible_object_categories(world_dir, graphs))
