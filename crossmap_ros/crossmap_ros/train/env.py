"""Batched navigation environment over any World (embedded or real graphs + features).

Everything a step needs is precomputed once per world in `WorldTables` (panorama features, the
padded candidate edges of every node, the view toward each edge, and per-scan all-pairs
shortest-path teacher actions), so observing B episodes is a few numpy gathers and stepping is
index arithmetic. The teacher action is the first edge of the shortest path from the *current*
node to the goal (STOP at the goal), so it stays defined when the agent leaves the reference path,
as R2R follower training requires.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from crossmap_ros.world.geometry import (
    NUM_VIEWS,
    candidate_angle_features_batch,
    view_angle_features_batch,
    view_index,
)

STOP = 0
"""Action index of STOP; candidate j is action 1 + j."""
STATISTICS_CHUNK = 1 << 22
"""float64 values per chunk of `WorldTables.view_statistics` (32 MB)."""


@dataclass
class WorldTables:
    """Per-world arrays indexed by a global node id; built once, shared by every env and batch."""

    keys: list[tuple[str, str]]
    """Global node id -> (scan, viewpoint)."""
    index: dict[tuple[str, str], int]
    features: np.ndarray
    """(M, 36, F) panorama features as the world's store keeps them: its rows, its dtype (float16
    or float32) and, for a memory-mapped store, its mapping, so a 3 GB ResNet-152 file is never
    copied whole; `panoramas` and `observe` gather rows through `feature_row` into float32."""
    feature_row: np.ndarray
    """(N,) int64 row of `features` for each global node id."""
    cand_target: np.ndarray
    """(N, C) int64 global id of each adjacent node, -1 where padded."""
    cand_heading: np.ndarray
    """(N, C) float32 absolute heading of each edge."""
    cand_elevation: np.ndarray
    cand_distance: np.ndarray
    cand_view: np.ndarray
    """(N, C) int64 panorama view toward each edge (geometry.view_index)."""
    cand_mask: np.ndarray
    """(N, C) bool real candidates."""
    scan_of: np.ndarray
    """(N,) int64 scan number of each node."""
    local_of: np.ndarray
    """(N,) int64 index of each node inside its scan."""
    teacher: list[np.ndarray]
    """Per scan (n, n) int16: action index (0 STOP, 1 + j) from node a toward goal b."""
    distance: list[np.ndarray]
    """Per scan (n, n) float32 shortest-path metres (inf if unreachable)."""

    @property
    def feature_dim(self) -> int:
        return int(self.features.shape[2])

    @property
    def max_candidates(self) -> int:
        return int(self.cand_target.shape[1])

    @classmethod
    def build(cls, world) -> WorldTables:
        """Precompute the tables for every node of every scan of `world` (graphs + features)."""
        keys: list[tuple[str, str]] = []
        scan_of: list[int] = []
        local_of: list[int] = []
        scans = sorted(world.graphs)
        for s, scan in enumerate(scans):
            for i, vp in enumerate(sorted(world.graphs[scan].nodes)):
                keys.append((scan, vp))
                scan_of.append(s)
                local_of.append(i)
        index = {key: i for i, key in enumerate(keys)}
        neighbours = [sorted(world.graphs[scan].neighbors(vp)) for scan, vp in keys]
        width = max(1, max((len(n) for n in neighbours), default=1))
        n_nodes = len(keys)
        target = np.full((n_nodes, width), -1, dtype=np.int64)
        heading = np.zeros((n_nodes, width), dtype=np.float32)
        elevation = np.zeros((n_nodes, width), dtype=np.float32)
        dist = np.zeros((n_nodes, width), dtype=np.float32)
        view = np.zeros((n_nodes, width), dtype=np.int64)
        for g, ((scan, vp), adj) in enumerate(zip(keys, neighbours)):
            graph = world.graphs[scan]
            for j, other in enumerate(adj):
                h, e, d = graph.relative(vp, other)
                target[g, j] = index[(scan, other)]
                heading[g, j], elevation[g, j], dist[g, j] = h, e, d
                view[g, j] = view_index(h, e)
        tables = cls(
            keys=keys, index=index, features=world.features.array, feature_row=world.features.rows_of(keys),
            cand_target=target, cand_heading=heading,
            cand_elevation=elevation, cand_distance=dist, cand_view=view, cand_mask=target >= 0,
            scan_of=np.asarray(scan_of, dtype=np.int64), local_of=np.asarray(local_of, dtype=np.int64),
            teacher=[], distance=[],
        )
        for s, scan in enumerate(scans):
            teacher, distance = tables._scan_teacher(np.flatnonzero(tables.scan_of == s), world.graphs[scan])
            tables.teacher.append(teacher)
            tables.distance.append(distance)
        return tables

    def _scan_teacher(self, nodes: np.ndarray, graph) -> tuple[np.ndarray, np.ndarray]:
        """All-pairs shortest paths of one scan -> (teacher action table, distance table)."""
        n = len(nodes)
        first = int(nodes[0])
        rows, cols, weights = [], [], []
        for local, g in enumerate(nodes):
            for j in np.flatnonzero(self.cand_mask[g]):
                rows.append(local)
                cols.append(int(self.cand_target[g, j]) - first)
                weights.append(max(1e-6, graph.edge_length(self.keys[g][1], self.keys[int(self.cand_target[g, j])][1])))
        matrix = csr_matrix((weights, (rows, cols)), shape=(n, n))
        distance, predecessor = dijkstra(matrix, directed=False, return_predecessors=True)
        # predecessor[goal, cur] is the node before `cur` on the path goal -> cur, i.e. the next
        # node from `cur` toward `goal` (the graph is undirected).
        next_hop = predecessor.T + first
        targets = self.cand_target[nodes]  # (n, C) global ids
        hit = next_hop[:, :, None] == targets[:, None, :]  # (cur, goal, C)
        teacher = np.where(hit.any(axis=2), hit.argmax(axis=2) + 1, STOP).astype(np.int16)
        return teacher, distance.astype(np.float32)

    def panoramas(self, nodes: np.ndarray) -> np.ndarray:
        """(K, 36, F) float32 panorama features of global node ids `nodes` (a fresh array)."""
        return self.features[self.feature_row[nodes]].astype(np.float32, copy=False)

    def view_statistics(self, scans: Iterable[str]) -> tuple[np.ndarray, np.ndarray]:
        """Per-channel mean and std (F,) float32 of the 36 view features of every node of `scans`.

        Read in chunks and merged in float64 (Chan's pairwise update), so a memory-mapped ResNet
        store is never loaded whole and a large mean costs no precision. A channel whose std is
        below 1e-6 (constant, e.g. unused in these scans) gets std 1: it is centred, not blown up.
        KeyError naming the scans the tables do not have.
        """
        wanted = set(scans)
        missing = sorted(wanted - {scan for scan, _ in self.keys})
        if missing or not wanted:
            raise KeyError(f"view statistics: no nodes of scan(s) {missing or '(none given)'} in the tables")
        rows = np.unique(self.feature_row[[i for i, (scan, _) in enumerate(self.keys) if scan in wanted]])
        dim = self.feature_dim
        chunk = max(1, STATISTICS_CHUNK // (NUM_VIEWS * dim))
        count, mean, m2 = 0, np.zeros(dim), np.zeros(dim)
        for start in range(0, len(rows), chunk):
            x = np.asarray(self.features[rows[start:start + chunk]], dtype=np.float64).reshape(-1, dim)
            n, part_mean = len(x), x.mean(axis=0)
            delta, total = part_mean - mean, count + len(x)
            m2 += ((x - part_mean) ** 2).sum(axis=0) + delta**2 * count * n / total
            mean += delta * n / total
            count = total
        std = np.sqrt(m2 / count)
        return mean.astype(np.float32), np.where(std < 1e-6, 1.0, std).astype(np.float32)

    def node_ids(self, scan: str, viewpoints: Sequence[str]) -> np.ndarray:
        return np.asarray([self.index[(scan, vp)] for vp in viewpoints], dtype=np.int64)

    def teacher_actions(self, nodes: np.ndarray, goals: np.ndarray) -> np.ndarray:
        """(K,) int64 shortest-path action from each node toward each goal (same scan)."""
        out = np.empty(len(nodes), dtype=np.int64)
        for i, (node, goal) in enumerate(zip(nodes, goals)):
            out[i] = self.teacher[self.scan_of[node]][self.local_of[node], self.local_of[goal]]
        return out

    def distances(self, nodes: np.ndarray, goals: np.ndarray) -> np.ndarray:
        """(K,) float32 shortest-path metres between node pairs of the same scan."""
        return np.asarray(
            [self.distance[self.scan_of[a]][self.local_of[a], self.local_of[b]] for a, b in zip(nodes, goals)],
            dtype=np.float32,
        )

    def observe(self, nodes: np.ndarray, headings: np.ndarray, blind: bool = False) -> Observation:
        """Step tensors for K (node, agent heading) pairs; `blind` zeroes all visual features.

        The angles come from geometry's batched encoders, the ones the robot and the speaker use."""
        view_angles = view_angle_features_batch(headings)
        cand_angles = candidate_angle_features_batch(
            headings, self.cand_heading[nodes], self.cand_elevation[nodes], self.cand_distance[nodes]
        )
        mask = self.cand_mask[nodes]
        cand_angles[~mask] = 0.0
        if blind:
            views = np.zeros((len(nodes), NUM_VIEWS, self.feature_dim), dtype=np.float32)
            cand_feats = np.zeros((len(nodes), self.max_candidates, self.feature_dim), dtype=np.float32)
        else:
            views = self.panoramas(nodes)
            cand_feats = views[np.arange(len(nodes))[:, None], self.cand_view[nodes]]
            cand_feats[~mask] = 0.0
        return Observation(views, view_angles, cand_feats, cand_angles, mask)


@dataclass
class Observation:
    """Numpy step tensors for K agents, in the shapes of model.NavBatch without the T axis."""

    views: np.ndarray
    """(K, 36, F)"""
    view_angles: np.ndarray
    """(K, 36, 4) relative to the agent heading."""
    cand_feats: np.ndarray
    """(K, C, F) view toward each candidate edge."""
    cand_angles: np.ndarray
    """(K, C, 5)"""
    cand_mask: np.ndarray
    """(K, C) bool"""

    def take(self, rows: np.ndarray) -> Observation:
        """The observation of the chosen agents only."""
        return Observation(
            self.views[rows], self.view_angles[rows], self.cand_feats[rows], self.cand_angles[rows],
            self.cand_mask[rows],
        )

    def action_inputs(self, actions: np.ndarray) -> np.ndarray:
        """(K, F + 5) action token of each chosen action: edge view ++ edge angles; STOP -> zeros."""
        k = np.arange(len(actions))
        slot = np.maximum(actions - 1, 0)
        token = np.concatenate([self.cand_feats[k, slot], self.cand_angles[k, slot]], axis=1)
        token[actions == STOP] = 0.0
        return token


@dataclass(frozen=True)
class EpisodeStart:
    """Where one navigation episode starts and ends: the env needs nothing else."""

    instr_id: str
    scan: str
    start: str
    heading: float
    goal: str


class NavEnv:
    """B agents moving on the graph; actions are 0 (STOP) or 1 + candidate index."""

    def __init__(self, tables: WorldTables, max_steps: int, blind: bool = False) -> None:
        self.tables = tables
        self.max_steps = max_steps
        self.blind = blind

    def reset(self, episodes: Sequence[EpisodeStart]) -> Observation:
        t = self.tables
        self.episodes = list(episodes)
        self.node = np.asarray([t.index[(e.scan, e.start)] for e in episodes], dtype=np.int64)
        self.goal = np.asarray([t.index[(e.scan, e.goal)] for e in episodes], dtype=np.int64)
        self.heading = np.asarray([e.heading for e in episodes], dtype=np.float64)
        self.done = np.zeros(len(episodes), dtype=bool)
        self.steps = 0
        self.paths: list[list[tuple[str, float]]] = [[(e.start, e.heading)] for e in episodes]
        return self.observe()

    def observe(self) -> Observation:
        return self.tables.observe(self.node, self.heading, self.blind)

    def teacher(self) -> np.ndarray:
        """(B,) shortest-path action from each agent's current node."""
        return self.tables.teacher_actions(self.node, self.goal)

    def step(self, actions: np.ndarray) -> Observation:
        """Apply one action per agent (ignored for finished agents); returns the new observation."""
        actions = np.asarray(actions, dtype=np.int64)
        moving = ~self.done & (actions != STOP)
        slot = actions[moving] - 1
        rows = self.node[moving]
        if (slot < 0).any() or not self.tables.cand_mask[rows, slot].all():
            raise ValueError("action names a padded candidate")
        self.heading[moving] = self.tables.cand_heading[rows, slot]
        self.node[moving] = self.tables.cand_target[rows, slot]
        for b in np.flatnonzero(moving):
            self.paths[b].append((self.tables.keys[self.node[b]][1], float(self.heading[b])))
        self.done |= actions == STOP
        self.steps += 1
        if self.steps >= self.max_steps:
            self.done[:] = True
        return self.observe()

    def trajectories(self) -> list[dict]:
        """R2R-format trajectories: [{"instr_id", "trajectory": [[vp, heading, elevation], ...]}]."""
        return [
            {"instr_id": e.instr_id, "trajectory": [[vp, h, 0.0] for vp, h in path]}
            for e, path in zip(self.episodes, self.paths)
        ]
