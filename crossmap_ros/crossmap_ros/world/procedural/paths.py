"""R2R-like path sampling: shortest paths of 4-7 viewpoints and 5-20 m, mostly across rooms."""

from __future__ import annotations

import math
from dataclasses import dataclass

import networkx as nx
import numpy as np

from crossmap_ros.world.procedural.house import House

MIN_VIEWPOINTS, MAX_VIEWPOINTS = 4, 7
MIN_LENGTH, MAX_LENGTH = 5.0, 20.0


@dataclass(frozen=True)
class PathSample:
    """A path (viewpoint indices), its length in metres and a start heading in radians."""

    path: tuple[int, ...]
    length: float
    heading: float


def candidate_paths(house: House) -> list[tuple[tuple[int, ...], float]]:
    """Every start-goal shortest path within the R2R step and length limits."""
    out = []
    for start in range(len(house.viewpoints)):
        lengths, paths = nx.single_source_dijkstra(house.graph, start, weight="weight")
        for goal in sorted(paths):
            path = paths[goal]
            if MIN_VIEWPOINTS <= len(path) <= MAX_VIEWPOINTS and MIN_LENGTH <= lengths[goal] <= MAX_LENGTH:
                out.append((tuple(path), float(lengths[goal])))
    return out


def _weight(house: House, path: tuple[int, ...]) -> float:
    """Prefer paths that change room and end in a room (not midway on a flight)."""
    w = 3.0 if house.room(path[0]).id != house.room(path[-1]).id else 1.0
    if house.viewpoints[path[-1]].on_stairs or house.viewpoints[path[0]].on_stairs:
        w *= 0.3
    return w


def sample_paths(house: House, counts: list[int], rng: np.random.Generator) -> list[list[PathSample]]:
    """Disjoint groups of distinct paths (e.g. train, val_seen, aug) of the requested sizes.

    Groups are filled in order from one weighted shuffle, so later groups get fewer paths when
    the house has too few candidates.
    """
    cands = candidate_paths(house)
    if not cands:
        return [[] for _ in counts]
    w = np.array([_weight(house, p) for p, _ in cands])
    keys = np.log(w) - np.log(-np.log(rng.uniform(1e-12, 1.0, len(cands))))  # Gumbel top-k
    order = np.argsort(-keys, kind="stable")
    groups, at = [], 0
    for n in counts:
        chosen = order[at:at + n]
        at += len(chosen)
        groups.append([PathSample(cands[i][0], round(cands[i][1], 2), round(float(rng.uniform(0, 2 * math.pi)), 3))
                       for i in chosen])
    return groups
