"""Panorama features for real Matterport graphs computed from connectivity alone (no images).

For each of the 36 views of a viewpoint, the features describe what the connectivity lets one
"see" in that view's sector (heading bin x elevation band, the sectors of `geometry.view_index`).
Each other included viewpoint j contributes two probe points: its camera (position) and the floor
under it (position - height). A probe falls in the view whose sector contains the ray to it, so
near floor points land in the downward views, stairs in the upward or downward ones.

Per view (dims 0-13), then per viewpoint, repeated in every view (dims 14-17): see FEATURE_NAMES.
Distances are 3-D metres; "near" values are exp(-d / 3 m) (0 when nothing is in the sector);
"dz" is the camera height difference target - source. Deterministic, float32.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from pathlib import Path

import numpy as np

from crossmap_ros.world.features import write_tsv
from crossmap_ros.world.geometry import NUM_VIEWS, view_indices
from crossmap_ros.world.graph import NavGraph, load_scans

FEATURE_NAMES: tuple[str, ...] = (
    "visible_probes_0_2m",  # log1p(count) of visible probes at distance [0, 2) m
    "visible_probes_2_4m",  # ... [2, 4) m
    "visible_probes_4_8m",  # ... [4, 8) m
    "visible_probes_8m_up",  # ... [8, inf) m
    "visible_near",  # exp(-d/3) of the nearest visible probe
    "visible_far",  # log1p(d) of the farthest visible probe: a free-space depth proxy
    "occluded_same_floor",  # log1p(count) of non-visible viewpoints with |dz| < 1 m: walls
    "occluded_near",  # exp(-d/3) of the nearest of those
    "navigable_count",  # count of navigable neighbours (camera probe) in the sector
    "navigable_near",  # exp(-d/3) of the nearest navigable neighbour
    "navigable_dz",  # mean dz of navigable neighbours in the sector
    "visible_dz",  # mean dz of visible viewpoints (camera probes) in the sector
    "visible_up",  # log1p(count) of visible viewpoints with dz > 1 m (stairs up)
    "visible_down",  # log1p(count) of visible viewpoints with dz < -1 m (stairs down)
    "degree",  # log1p(number of navigable neighbours) of the viewpoint
    "visible_total",  # log1p(number of visible viewpoints)
    "floor_level",  # (z - lowest z of the scan) / 3 m: which storey
    "max_edge_dz",  # largest |dz| over the viewpoint's edges: on stairs
)
GEOMETRY_FEATURE_DIM = len(FEATURE_NAMES)
NEAR_SCALE = 3.0
DISTANCE_BINS = np.array([2.0, 4.0, 8.0])
STAIR_DZ = 1.0


def _matrices(graph: NavGraph) -> tuple[list[str], np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Node ids, camera positions, heights, visibility and adjacency as arrays."""
    ids = graph.nodes
    index = {vp: i for i, vp in enumerate(ids)}
    n = len(ids)
    pos = np.array([graph.position(vp) for vp in ids], dtype=np.float64).reshape(n, 3)
    heights = np.array([graph.height(vp) for vp in ids], dtype=np.float64)
    visible = np.zeros((n, n), dtype=bool)
    adjacent = np.zeros((n, n), dtype=bool)
    for i, vp in enumerate(ids):
        visible[i, [index[v] for v in graph.visible.get(vp, ())]] = True
        adjacent[i, [index[v] for v in graph.neighbors(vp)]] = True
    visible |= adjacent  # a navigable neighbour is seen, whatever the visible matrix says
    return ids, pos, heights, visible, adjacent


def _count(cells: np.ndarray, mask: np.ndarray, size: int) -> np.ndarray:
    return np.bincount(cells[mask], minlength=size).astype(np.float64)


def _extreme(cells: np.ndarray, values: np.ndarray, mask: np.ndarray, size: int, largest: bool) -> np.ndarray:
    """Per-cell max (or min) of values over mask; nan where no value."""
    out = np.full(size, -np.inf if largest else np.inf)
    (np.maximum if largest else np.minimum).at(out, cells[mask], values[mask])
    out[np.isinf(out)] = np.nan
    return out


def _mean(cells: np.ndarray, values: np.ndarray, mask: np.ndarray, size: int) -> np.ndarray:
    total = np.bincount(cells[mask], weights=values[mask], minlength=size)
    count = _count(cells, mask, size)
    return np.divide(total, count, out=np.zeros(size), where=count > 0)


def _near(distance: np.ndarray) -> np.ndarray:
    return np.nan_to_num(np.exp(-distance / NEAR_SCALE), nan=0.0)


def _probe_cells(pos: np.ndarray, probes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Flattened (source, view) cell index and 3-D distance of every (source, probe) pair."""
    n = len(pos)
    delta = probes[None, :, :] - pos[:, None, :]
    horizontal = np.hypot(delta[..., 0], delta[..., 1])
    sector = view_indices(np.arctan2(delta[..., 0], delta[..., 1]), np.arctan2(delta[..., 2], horizontal))
    cells = np.arange(n)[:, None] * NUM_VIEWS + sector
    return cells.ravel(), np.linalg.norm(delta, axis=2).ravel()


def scan_features(graph: NavGraph) -> dict[str, np.ndarray]:
    """{viewpoint: (36, GEOMETRY_FEATURE_DIM) float32} for one scan."""
    ids, pos, heights, visible, adjacent = _matrices(graph)
    n = len(ids)
    if n == 0:
        return {}
    size = n * NUM_VIEWS
    other = ~np.eye(n, dtype=bool)
    seen = (visible & other).ravel()
    floor = pos.copy()
    floor[:, 2] -= heights
    camera = _probe_cells(pos, pos)
    per_view = np.zeros((size, 14))
    for cells, dist in (camera, _probe_cells(pos, floor)):
        bins = np.digitize(dist, DISTANCE_BINS)
        for b in range(len(DISTANCE_BINS) + 1):
            per_view[:, b] += _count(cells, seen & (bins == b), size)
        per_view[:, 4] = np.fmax(per_view[:, 4], _near(_extreme(cells, dist, seen, size, largest=False)))
        farthest = np.nan_to_num(np.log1p(_extreme(cells, dist, seen, size, largest=True)))
        per_view[:, 5] = np.fmax(per_view[:, 5], farthest)
    per_view[:, 0:4] = np.log1p(per_view[:, 0:4])
    cells, dist = camera
    dz_matrix = pos[None, :, 2] - pos[:, None, 2]
    dz = dz_matrix.ravel()
    hidden = (~visible & other & (np.abs(dz_matrix) < STAIR_DZ)).ravel()
    nav = adjacent.ravel()
    per_view[:, 6] = np.log1p(_count(cells, hidden, size))
    per_view[:, 7] = _near(_extreme(cells, dist, hidden, size, largest=False))
    per_view[:, 8] = _count(cells, nav, size)
    per_view[:, 9] = _near(_extreme(cells, dist, nav, size, largest=False))
    per_view[:, 10] = _mean(cells, dz, nav, size)
    per_view[:, 11] = _mean(cells, dz, seen, size)
    per_view[:, 12] = np.log1p(_count(cells, seen & (dz > STAIR_DZ), size))
    per_view[:, 13] = np.log1p(_count(cells, seen & (dz < -STAIR_DZ), size))
    per_node = np.stack(
        [
            np.log1p(adjacent.sum(axis=1)),
            np.log1p((visible & other).sum(axis=1)),
            (pos[:, 2] - pos[:, 2].min()) / 3.0,
            np.where(adjacent, np.abs(dz_matrix), 0.0).max(axis=1),
        ],
        axis=1,
    )
    out = np.concatenate(
        [per_view.reshape(n, NUM_VIEWS, 14), np.repeat(per_node[:, None, :], NUM_VIEWS, axis=1)], axis=2
    ).astype(np.float32)
    return {vp: out[i] for i, vp in enumerate(ids)}


def iter_features(graphs: Iterable[NavGraph]) -> Iterator[tuple[str, str, np.ndarray]]:
    """(scan, viewpoint, features) for every viewpoint of every graph, in graph order."""
    for graph in graphs:
        for vp, feats in scan_features(graph).items():
            yield graph.scan, vp, feats


def write_geometry_features(
    connectivity_dir: str | Path, out: str | Path, scans: list[str] | None = None, progress: bool = True
) -> int:
    """Compute geometry features for the scans of a connectivity directory into an R2R TSV."""
    graphs = load_scans(connectivity_dir, scans)
    items: Iterable[NavGraph] = graphs.values()
    if progress:
        from tqdm import tqdm

        items = tqdm(items, total=len(graphs), desc="geometry features", unit="scan")
    return write_tsv(out, iter_features(items))
