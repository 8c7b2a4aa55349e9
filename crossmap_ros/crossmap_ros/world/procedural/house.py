"""One generated house: layout, objects, viewpoints, edges and ids, plus its drawing record."""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from functools import cached_property
from typing import Any

import networkx as nx
import numpy as np

from crossmap_ros.world.procedural.layout import Layout, Room, make_layout
from crossmap_ros.world.procedural.objects import PlacedObject, furnish
from crossmap_ros.world.procedural.viewpoints import Viewpoint, connect, place_viewpoints
from crossmap_ros.world.procedural.visibility import clear

MAX_TRIES = 20


@dataclass
class House:
    """Everything generated for one scan; `ids[i]` is the Matterport-style id of viewpoint i."""

    scan: str
    layout: Layout
    objects: list[PlacedObject]
    viewpoints: list[Viewpoint]
    edges: list[tuple[int, int]]
    ids: list[str]

    @cached_property
    def positions(self) -> np.ndarray:
        return np.array([v.position for v in self.viewpoints])

    @cached_property
    def graph(self) -> nx.Graph:
        """Viewpoint-index graph weighted by 3-D edge length (as the R2R loader weighs them)."""
        g = nx.Graph()
        g.add_nodes_from(range(len(self.viewpoints)))
        for a, b in self.edges:
            g.add_edge(a, b, weight=float(np.linalg.norm(self.positions[a] - self.positions[b])))
        return g

    def room(self, vp: int) -> Room:
        return self.layout.rooms[self.viewpoints[vp].room]

    def walls(self, floor: int) -> np.ndarray:
        return np.array([[*w.a, *w.b] for w in self.layout.walls if w.floor == floor]).reshape(-1, 4)

    def visible_objects(self, vp: int, radius: float) -> list[tuple[PlacedObject, float]]:
        """Objects on the viewpoint's floor within `radius` (horizontal) and in line of sight."""
        v = self.viewpoints[vp]
        objs = [o for o in self.objects if o.floor == v.floor]
        if not objs:
            return []
        pts = np.array([o.position[:2] for o in objs])
        dist = np.linalg.norm(pts - np.array(v.position[:2]), axis=1)
        seen = clear(np.repeat([v.position[:2]], len(objs), axis=0), pts, self.walls(v.floor))
        return sorted(((o, float(d)) for o, d, s in zip(objs, dist, seen) if s and d <= radius), key=lambda t: t[1])

    def visible_pairs(self, max_range: float = 12.0) -> list[tuple[int, int]]:
        """Viewpoint pairs on one floor with a clear line of sight (Matterport's `visible`)."""
        pairs: list[tuple[int, int]] = []
        for f in range(self.layout.floors):
            idx = np.array([v.index for v in self.viewpoints if v.floor == f])
            if len(idx) < 2:
                continue
            ii, jj = np.triu_indices(len(idx), k=1)
            a, b = idx[ii], idx[jj]
            near = np.linalg.norm(self.positions[a, :2] - self.positions[b, :2], axis=1) <= max_range
            a, b = a[near], b[near]
            ok = clear(self.positions[a, :2], self.positions[b, :2], self.walls(f))
            pairs.extend((int(p), int(q)) for p, q in zip(a[ok], b[ok]))
        return pairs

    def record(self) -> dict[str, Any]:
        """The houses/<scan>.json content: what drawing and inspection need."""
        lay = self.layout
        return {
            "scan": self.scan,
            "floors": lay.floors,
            "floor_height": lay.floor_height,
            "rooms": [{"id": r.id, "type": r.type, "floor": r.floor, "rect": list(r.rect)} for r in lay.rooms],
            "walls": [{"floor": w.floor, "a": list(w.a), "b": list(w.b), "exterior": w.exterior} for w in lay.walls],
            "doors": [{"floor": d.floor, "a": list(d.a), "b": list(d.b), "rooms": list(d.rooms), "kind": d.kind}
                      for d in lay.doors],
            "objects": [{"id": o.id, "category": o.category, "room": o.room, "floor": o.floor,
                         "position": list(o.position), "size": list(o.size)} for o in self.objects],
            "viewpoints": [{"image_id": self.ids[v.index], "floor": v.floor, "room": v.room,
                            "on_stairs": v.on_stairs} for v in self.viewpoints],
        }


def viewpoint_id(scan: str, index: int) -> str:
    """A stable 32-hex id, shaped like Matterport's image ids."""
    return hashlib.md5(f"{scan}/{index}".encode()).hexdigest()


def build_house(scan: str, rng: np.random.Generator, floors: int | None = None) -> House:
    """Sample a house; re-sample (same stream, so still deterministic) if it cannot be connected."""
    for _ in range(MAX_TRIES):
        layout = make_layout(rng, floors)
        objects = furnish(layout, rng)
        vps = place_viewpoints(layout, objects, rng)
        try:
            edges = connect(layout, vps)
        except RuntimeError:
            continue
        return House(scan, layout, objects, vps, edges, [viewpoint_id(scan, v.index) for v in vps])
    raise RuntimeError(f"{scan}: no connected house in {MAX_TRIES} tries")
