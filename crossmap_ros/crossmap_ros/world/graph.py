"""Navigation graphs in the Matterport3D connectivity schema, built as the R2R simulator builds them.

A connectivity file `<scan>_connectivity.json` is a JSON list with one entry per viewpoint:
`image_id`, `pose` (4x4 row-major camera pose, position = pose[3], pose[7], pose[11]),
`included`, `visible` and `unobstructed` (one flag per entry of the list) and `height` (camera
height above the floor). The graph has a node per included viewpoint and an edge for every
unobstructed pair whose ends are both included, weighted by the 3-D distance between positions.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import networkx as nx
import numpy as np

from crossmap_ros.world.geometry import heading_elevation


class ConnectivityFormatError(ValueError):
    """A connectivity file is malformed; the message names the file, viewpoint and field."""


class NoPathError(ValueError):
    """Two viewpoints of one scan are not connected."""


class NavGraph:
    """One scan's navigation graph with cached shortest paths (networkx inside)."""

    def __init__(self, scan: str, graph: nx.Graph, visible: Mapping[str, frozenset[str]] | None = None) -> None:
        self.scan = scan
        self.graph = graph
        self.visible = visible or {}
        """Viewpoints (included) that each viewpoint can see, from the `visible` matrix."""
        self._dijkstra: dict[str, tuple[dict[str, float], dict[str, list[str]]]] = {}

    @property
    def nodes(self) -> list[str]:
        """Included viewpoint ids in file order."""
        return list(self.graph.nodes)

    def __contains__(self, vp: object) -> bool:
        return vp in self.graph

    def __len__(self) -> int:
        return self.graph.number_of_nodes()

    def _node(self, vp: str) -> dict[str, Any]:
        try:
            return self.graph.nodes[vp]
        except KeyError:
            raise KeyError(f"scan {self.scan}: unknown viewpoint {vp}") from None

    def position(self, vp: str) -> np.ndarray:
        """(3,) float64 camera position of `vp` in metres."""
        return self._node(vp)["position"]

    def height(self, vp: str) -> float:
        """Camera height of `vp` above the floor (metres)."""
        return float(self._node(vp)["height"])

    def neighbors(self, vp: str) -> list[str]:
        """Viewpoints reachable from `vp` in one edge, in a fixed order."""
        self._node(vp)
        return list(self.graph.adj[vp])

    def has_edge(self, a: str, b: str) -> bool:
        """True if a and b are joined by a navigable edge."""
        return self.graph.has_edge(a, b)

    def edge_length(self, a: str, b: str) -> float:
        """Length (metres) of the edge a-b; KeyError if there is none."""
        try:
            return float(self.graph.edges[a, b]["weight"])
        except KeyError:
            raise KeyError(f"scan {self.scan}: no edge between {a} and {b}") from None

    def _from(self, source: str) -> tuple[dict[str, float], dict[str, list[str]]]:
        """Single-source Dijkstra from `source`, computed once and cached (metrics call this a lot)."""
        cached = self._dijkstra.get(source)
        if cached is None:
            self._node(source)
            cached = nx.single_source_dijkstra(self.graph, source, weight="weight")
            self._dijkstra[source] = cached
        return cached

    def distance(self, a: str, b: str) -> float:
        """Shortest-path length in metres from a to b (inf if not connected)."""
        self._node(b)
        return float(self._from(a)[0].get(b, math.inf))

    def shortest_path(self, a: str, b: str) -> list[str]:
        """Viewpoints of a shortest path from a to b, both ends included."""
        self._node(b)
        path = self._from(a)[1].get(b)
        if path is None:
            raise NoPathError(f"scan {self.scan}: no path from {a} to {b}")
        return list(path)

    def path_length(self, path: Sequence[str]) -> float:
        """Summed edge lengths of a path given as viewpoints; KeyError on a missing edge."""
        return float(sum(self.edge_length(a, b) for a, b in zip(path[:-1], path[1:])))

    def relative(self, a: str, b: str) -> tuple[float, float, float]:
        """(heading, elevation, distance) of b seen from a: R2R conventions, 3-D metres."""
        pa, pb = self.position(a), self.position(b)
        heading, elevation = heading_elevation(pa, pb)
        return heading, elevation, float(np.linalg.norm(pb - pa))

    def __repr__(self) -> str:
        return f"NavGraph({self.scan!r}, {len(self)} viewpoints, {self.graph.number_of_edges()} edges)"


def scan_of(path: Path) -> str:
    """Scan id from a file name `<scan>_connectivity.json`."""
    name = path.name
    suffix = "_connectivity.json"
    return name[: -len(suffix)] if name.endswith(suffix) else path.stem


def load_connectivity(path: str | Path, scan: str | None = None) -> NavGraph:
    """Read one Matterport connectivity file into a NavGraph (reference simulator semantics)."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"connectivity file not found: {path}")
    try:
        entries = json.loads(path.read_text())
    except json.JSONDecodeError as error:
        raise ConnectivityFormatError(f"{path}: not valid JSON ({error})") from None
    if not isinstance(entries, list) or not entries:
        raise ConnectivityFormatError(f"{path}: expected a non-empty JSON list of viewpoints")
    ids, positions, heights, included, unobstructed, visible = _parse_entries(entries, path)
    return _build(scan or scan_of(path), ids, positions, heights, included, unobstructed, visible)


_FIELDS = ("image_id", "pose", "included", "visible", "unobstructed", "height")


def _parse_entries(entries: list[Any], path: Path) -> tuple[list[str], np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Check every field of every entry; errors name the file, entry and field."""
    n = len(entries)
    ids: list[str] = []
    positions = np.zeros((n, 3))
    heights = np.zeros(n)
    included = np.zeros(n, dtype=bool)
    unobstructed = np.zeros((n, n), dtype=bool)
    visible = np.zeros((n, n), dtype=bool)
    seen: set[str] = set()
    for i, entry in enumerate(entries):
        where = f"{path}: entry {i}"
        if not isinstance(entry, dict):
            raise ConnectivityFormatError(f"{where}: expected an object, got {type(entry).__name__}")
        if isinstance(entry.get("image_id"), str):
            where = f"{path}: viewpoint {entry['image_id']} (entry {i})"
        missing = [f for f in _FIELDS if f not in entry]
        if missing:
            raise ConnectivityFormatError(f"{where}: missing field(s) {missing}")
        vp = entry["image_id"]
        if not isinstance(vp, str) or not vp:
            raise ConnectivityFormatError(f"{where}: field 'image_id' must be a non-empty string")
        if vp in seen:
            raise ConnectivityFormatError(f"{where}: duplicate image_id")
        seen.add(vp)
        ids.append(vp)
        positions[i] = _position(entry["pose"], where)
        heights[i] = _number(entry["height"], "height", where)
        if not isinstance(entry["included"], bool):
            raise ConnectivityFormatError(f"{where}: field 'included' must be true or false")
        included[i] = entry["included"]
        unobstructed[i] = _flags(entry["unobstructed"], "unobstructed", n, where)
        visible[i] = _flags(entry["visible"], "visible", n, where)
    return ids, positions, heights, included, unobstructed, visible


def _number(value: Any, field: str, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ConnectivityFormatError(f"{where}: field '{field}' must be a finite number, got {value!r}")
    return float(value)


def _position(pose: Any, where: str) -> np.ndarray:
    if not isinstance(pose, list) or len(pose) != 16:
        raise ConnectivityFormatError(f"{where}: field 'pose' must be a list of 16 numbers (4x4 row-major)")
    return np.array([_number(pose[k], f"pose[{k}]", where) for k in (3, 7, 11)])


def _flags(values: Any, field: str, n: int, where: str) -> list[bool]:
    if not isinstance(values, list) or len(values) != n:
        got = len(values) if isinstance(values, list) else type(values).__name__
        raise ConnectivityFormatError(f"{where}: field '{field}' must be a list of {n} booleans, got {got}")
    if not all(isinstance(v, bool) for v in values):
        raise ConnectivityFormatError(f"{where}: field '{field}' must hold only true/false")
    return values


def _build(
    scan: str,
    ids: list[str],
    positions: np.ndarray,
    heights: np.ndarray,
    included: np.ndarray,
    unobstructed: np.ndarray,
    visible: np.ndarray,
) -> NavGraph:
    """Nodes for included viewpoints; an edge where either direction is unobstructed (as the simulator)."""
    graph = nx.Graph()
    for i in np.flatnonzero(included):
        graph.add_node(ids[i], position=positions[i], height=float(heights[i]))
    both = included[:, None] & included[None, :]
    links = np.triu((unobstructed | unobstructed.T) & both, k=1)
    rows, cols = np.nonzero(links)
    lengths = np.linalg.norm(positions[rows] - positions[cols], axis=1)
    graph.add_weighted_edges_from((ids[i], ids[j], float(w)) for i, j, w in zip(rows, cols, lengths))
    seen = visible & both
    np.fill_diagonal(seen, False)
    vis = {ids[i]: frozenset(ids[j] for j in np.flatnonzero(seen[i])) for i in np.flatnonzero(included)}
    return NavGraph(scan, graph, vis)


def read_scan_list(path: str | Path) -> list[str]:
    """Scan ids, one per line, from a scans.txt file (blank lines ignored)."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"scan list not found: {path}")
    return [line.strip() for line in path.read_text().splitlines() if line.strip()]


def load_scans(directory: str | Path, scans: Iterable[str] | None = None) -> dict[str, NavGraph]:
    """Load `<scan>_connectivity.json` for the given scans (default: scans.txt, else every file)."""
    directory = Path(directory)
    if not directory.is_dir():
        raise FileNotFoundError(f"connectivity directory not found: {directory}")
    if scans is None:
        listing = directory / "scans.txt"
        if listing.is_file():
            scans = read_scan_list(listing)
        else:
            scans = sorted(scan_of(p) for p in directory.glob("*_connectivity.json"))
    return {scan: load_connectivity(directory / f"{scan}_connectivity.json", scan) for scan in scans}


def write_connectivity(
    path: str | Path,
    positions: Mapping[str, Sequence[float]],
    heights: Mapping[str, float],
    edges: Iterable[tuple[str, str]],
    visible: Iterable[tuple[str, str]] | None = None,
) -> None:
    """Write a Matterport connectivity file: identity-rotation poses, symmetric flag matrices.

    `edges` become the `unobstructed` matrix; `visible` pairs (default: the edges) are added to
    the edges to form the `visible` matrix, since a navigable neighbour is always visible. All
    viewpoints are written as included.
    """
    path = Path(path)
    ids = list(positions)
    index = {vp: i for i, vp in enumerate(ids)}
    n = len(ids)
    unobstructed = np.zeros((n, n), dtype=bool)
    seen = np.zeros((n, n), dtype=bool)
    edges = list(edges)
    for matrix, pairs in ((unobstructed, edges), (seen, edges), (seen, visible or ())):
        for a, b in pairs:
            if a not in index or b not in index:
                raise KeyError(f"{path}: pair ({a}, {b}) names a viewpoint without a position")
            if a == b:
                raise ValueError(f"{path}: pair ({a}, {b}) joins a viewpoint to itself")
            matrix[index[a], index[b]] = matrix[index[b], index[a]] = True
    entries = []
    for i, vp in enumerate(ids):
        x, y, z = (float(v) for v in positions[vp])
        if vp not in heights:
            raise KeyError(f"{path}: no height for viewpoint {vp}")
        entries.append(
            {
                "image_id": vp,
                "pose": [1.0, 0.0, 0.0, x, 0.0, 1.0, 0.0, y, 0.0, 0.0, 1.0, z, 0.0, 0.0, 0.0, 1.0],
                "included": True,
                "visible": seen[i].tolist(),
                "unobstructed": unobstructed[i].tolist(),
                "height": float(heights[vp]),
            }
        )
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(entries))
