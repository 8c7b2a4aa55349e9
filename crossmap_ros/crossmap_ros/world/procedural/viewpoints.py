"""Viewpoints and navigation edges: a jittered grid in each room, door-side points, stair chains.

Edges join viewpoints of one floor with a clear line of sight (never through a wall: across
rooms only through a door gap), thinned like Matterport graphs by dropping an edge when a
two-hop detour through a common neighbour is barely longer; floors are joined only by stairs.
"""

from __future__ import annotations

from dataclasses import dataclass

import networkx as nx
import numpy as np

from crossmap_ros.world.procedural.layout import Layout, Room
from crossmap_ros.world.procedural.objects import PlacedObject
from crossmap_ros.world.procedural.visibility import clear

SPACING = 2.0
JITTER = 0.3
WALL_MARGIN = 0.4
DOOR_OFFSET = 0.85
SNAP_RADIUS = 1.2
MERGE_RADIUS = 0.9
MAX_EDGE = 4.0
DETOUR = 1.05
CAMERA_HEIGHT = 1.5
BLOCKING = frozenset({"bed", "car", "dining table", "sofa", "bathtub", "piano", "workbench", "counter",
                      "shower", "coffee table", "desk", "fireplace", "wardrobe"})


@dataclass
class Viewpoint:
    """A panorama location: camera position (m), its floor and room; `on_stairs` for flight points."""

    index: int
    position: tuple[float, float, float]
    floor: int
    room: int
    on_stairs: bool = False


def place_viewpoints(layout: Layout, objects: list[PlacedObject], rng: np.random.Generator) -> list[Viewpoint]:
    """All viewpoints of the house, stair landings and flights included."""
    points: list[list[float]] = []  # x, y, floor, room
    for room in layout.rooms:
        if room.type != "stairs":
            points.extend([x, y, room.floor, room.id] for x, y in _grid(room, objects, rng))
    snapped: set[int] = set()
    for door in layout.doors:
        for rid in door.rooms:
            room = layout.rooms[rid]
            if room.type == "stairs":
                continue
            _snap(points, snapped, _door_side(door.centre, room), room)
    vps = [Viewpoint(i, (round(x, 2), round(y, 2), round(f * layout.floor_height + CAMERA_HEIGHT, 2)), int(f), int(r))
           for i, (x, y, f, r) in enumerate(points)]
    sw = layout.stairwell
    if sw is not None:
        stairs = {r.floor: r.id for r in layout.rooms if r.type == "stairs"}
        for f in range(layout.floors):
            z = f * layout.floor_height + CAMERA_HEIGHT
            vps.append(Viewpoint(len(vps), (sw.lanes[f % 2], sw.near_y, z), f, stairs[f]))
            if f + 1 < layout.floors:
                for step, lane in ((1, sw.lanes[f % 2]), (2, sw.lanes[(f + 1) % 2])):
                    vps.append(Viewpoint(len(vps), (lane, sw.far_y, round(z + step * layout.floor_height / 3, 2)),
                                         f, stairs[f], on_stairs=True))
    return vps


def _grid(room: Room, objects: list[PlacedObject], rng: np.random.Generator) -> list[tuple[float, float]]:
    """Jittered grid points of a room, nudged off large furniture."""
    x0, y0, x1, y1 = room.rect
    nx_, ny_ = max(1, round((x1 - x0) / SPACING)), max(1, round((y1 - y0) / SPACING))
    blockers = [o for o in objects if o.room == room.id and o.category in BLOCKING]
    out = []
    for i in range(nx_):
        for j in range(ny_):
            cx, cy = x0 + (i + 0.5) * (x1 - x0) / nx_, y0 + (j + 0.5) * (y1 - y0) / ny_
            best = (cx, cy)
            for _ in range(6):
                px = float(np.clip(cx + rng.uniform(-JITTER, JITTER), x0 + WALL_MARGIN, x1 - WALL_MARGIN))
                py = float(np.clip(cy + rng.uniform(-JITTER, JITTER), y0 + WALL_MARGIN, y1 - WALL_MARGIN))
                if x1 - x0 < 2 * WALL_MARGIN:
                    px = cx
                if y1 - y0 < 2 * WALL_MARGIN:
                    py = cy
                best = (px, py)
                if not any(abs(px - o.position[0]) < o.size[0] / 2 + 0.2 and abs(py - o.position[1]) < o.size[1] / 2 + 0.2
                           for o in blockers):
                    break
            out.append(best)
    return out


def _door_side(centre: tuple[float, float], room: Room) -> tuple[float, float]:
    """The point DOOR_OFFSET inside `room` in front of a door on its boundary."""
    x0, y0, x1, y1 = room.rect
    cx, cy = centre
    if abs(cx - x0) < 1e-6 or abs(cx - x1) < 1e-6:
        inward = 1.0 if abs(cx - x0) < 1e-6 else -1.0
        px = cx + inward * min(DOOR_OFFSET, (x1 - x0) / 2)
        return px, float(np.clip(cy, y0 + WALL_MARGIN, y1 - WALL_MARGIN))
    inward = 1.0 if abs(cy - y0) < 1e-6 else -1.0
    py = cy + inward * min(DOOR_OFFSET, (y1 - y0) / 2)
    return float(np.clip(cx, x0 + WALL_MARGIN, x1 - WALL_MARGIN)), py


def _snap(points: list[list[float]], snapped: set[int], target: tuple[float, float], room: Room) -> None:
    """Give the door a viewpoint at `target`: share a close door point, move a grid point, or add one."""
    mine = [i for i, p in enumerate(points) if p[3] == room.id]
    dist = {i: float(np.hypot(points[i][0] - target[0], points[i][1] - target[1])) for i in mine}
    shared = [i for i in mine if i in snapped and dist[i] < MERGE_RADIUS]
    free = [i for i in mine if i not in snapped and dist[i] < SNAP_RADIUS]
    if shared:
        i = min(shared, key=dist.__getitem__)
        points[i][:2] = [(points[i][0] + target[0]) / 2, (points[i][1] + target[1]) / 2]
        return
    if free:
        i = min(free, key=dist.__getitem__)
        points[i][:2] = list(target)
    else:
        points.append([target[0], target[1], room.floor, room.id])
        i = len(points) - 1
    snapped.add(i)


def connect(layout: Layout, vps: list[Viewpoint]) -> list[tuple[int, int]]:
    """Undirected edges (i < j): line-of-sight pairs in one room or two rooms a door joins, thinned,
    plus stair chains."""
    edges: set[tuple[int, int]] = set()
    pos = np.array([v.position for v in vps])
    joined = {frozenset(d.rooms) for d in layout.doors}
    rooms = np.array([v.room for v in vps])
    for f in range(layout.floors):
        walls = np.array([[*w.a, *w.b] for w in layout.walls if w.floor == f])
        idx = np.array([v.index for v in vps if v.floor == f and not v.on_stairs])
        if len(idx) < 2:
            continue
        ii, jj = np.triu_indices(len(idx), k=1)
        a, b = idx[ii], idx[jj]
        dist = np.linalg.norm(pos[a, :2] - pos[b, :2], axis=1)
        near = dist <= MAX_EDGE
        a, b, dist = a[near], b[near], dist[near]
        ok = clear(pos[a, :2], pos[b, :2], walls) & _door_rule(a, b, rooms, joined)
        edges |= _thin([(int(p), int(q), float(d)) for p, q, d, o in zip(a, b, dist, ok) if o])
        edges |= _join_components(idx, pos, walls, edges, rooms, joined)
    chain = [v.index for v in vps if layout.stairwell is not None and layout.rooms[v.room].type == "stairs"]
    for p, q in zip(chain[:-1], chain[1:]):
        edges.add((min(p, q), max(p, q)))
    return sorted(edges)


def _door_rule(a: np.ndarray, b: np.ndarray, rooms: np.ndarray, joined: set[frozenset[int]]) -> np.ndarray:
    """(N,) bool: the pair is in one room or in two rooms that share a door."""
    return np.array([ra == rb or frozenset((int(ra), int(rb))) in joined for ra, rb in zip(rooms[a], rooms[b])],
                    dtype=bool)


def _thin(candidates: list[tuple[int, int, float]]) -> set[tuple[int, int]]:
    """Drop long edges that a barely longer two-hop detour replaces (keeps connectivity)."""
    length = {(p, q): d for p, q, d in candidates}
    adj: dict[int, set[int]] = {}
    for p, q, _ in candidates:
        adj.setdefault(p, set()).add(q)
        adj.setdefault(q, set()).add(p)

    def d(p: int, q: int) -> float:
        return length[(min(p, q), max(p, q))]

    for p, q, dpq in sorted(candidates, key=lambda e: (-e[2], e[0], e[1])):
        if any(d(p, c) + d(c, q) < DETOUR * dpq for c in adj[p] & adj[q]):
            adj[p].discard(q)
            adj[q].discard(p)
    return {(p, q) for p, q, _ in candidates if q in adj[p]}


def _join_components(idx: np.ndarray, pos: np.ndarray, walls: np.ndarray, edges: set[tuple[int, int]],
                     rooms: np.ndarray, joined: set[frozenset[int]]) -> set[tuple[int, int]]:
    """Extra edges (shortest clear ones) joining the pieces of one floor's graph."""
    graph = nx.Graph()
    graph.add_nodes_from(int(i) for i in idx)
    graph.add_edges_from(e for e in edges if e[0] in graph and e[1] in graph)
    extra: set[tuple[int, int]] = set()
    while nx.number_connected_components(graph) > 1:
        comp = np.array(sorted(min(nx.connected_components(graph), key=min)))
        rest = np.array([i for i in idx if i not in set(comp.tolist())])
        ii, jj = np.meshgrid(comp, rest, indexing="ij")
        a, b = ii.ravel(), jj.ravel()
        dist = np.linalg.norm(pos[a, :2] - pos[b, :2], axis=1)
        ok = clear(pos[a, :2], pos[b, :2], walls) & _door_rule(a, b, rooms, joined)
        if not ok.any():
            raise RuntimeError("a floor's viewpoints cannot be connected without crossing a wall")
        k = int(np.argmin(np.where(ok, dist, np.inf)))
        e = (int(min(a[k], b[k])), int(max(a[k], b[k])))
        extra.add(e)
        graph.add_edge(*e)
    return extra
