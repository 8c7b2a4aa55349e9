"""R2R navigation metrics computed exactly as the reference R2R evaluators do.

All distances are shortest-path metres on the scan's navigation graph. The math only needs a
`distance(a, b)` callable, so it is independent of how graphs are loaded:

- TL: sum of distances between consecutive predicted viewpoints.
- NE: distance from the final viewpoint to the goal; OE: the smallest over the trajectory.
- SR / OSR: NE / OE below `SUCCESS_DISTANCE` (3 m, strict).
- SPL: SR * d(start, goal) / max(TL, d(start, goal), 0.01), with d the shortest start-goal distance
  (not the reference path's length, which can be longer).
- nDTW: exp(-DTW / (3 m * len(reference))); SDTW: SR * nDTW.
- CLS: coverage-weighted length score (Jain et al. 2019) with d_th = 3 m.

Consecutive repeats of a viewpoint (turning in place) are dropped before scoring, as the reference
does, so they change no metric.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass
import numpy as np

from crossmap_ros.eval.success import SUCCESS_DISTANCE
from crossmap_ros.eval.trajectories import index_instructions, validate_trajectory
from crossmap_ros.world.graph import NavGraph
from crossmap_ros.world.r2r import Episode

DistanceFn = Callable[[str, str], float]
METRIC_KEYS: tuple[str, ...] = ("SR", "OSR", "SPL", "nDTW", "SDTW", "CLS", "TL", "NE", "OE")


@dataclass(frozen=True)
class NavScores:
    """One episode's metrics: SR, OSR, SPL, nDTW, SDTW, CLS in [0, 1]; TL, NE, OE in metres."""

    SR: float
    OSR: float
    SPL: float
    nDTW: float
    SDTW: float
    CLS: float
    TL: float
    NE: float
    OE: float

    def as_dict(self) -> dict[str, float]:
        """Plain dict in `METRIC_KEYS` order, for JSON output."""
        return asdict(self)


@dataclass(frozen=True)
class EpisodeResult:
    """The scores of one submitted trajectory, with the episode it was scored against."""

    instr_id: str
    path_id: int | str
    scan: str
    scores: NavScores

    def as_dict(self) -> dict[str, object]:
        """Flat dict (ids then metrics), for per-episode JSON output."""
        return {"instr_id": self.instr_id, "path_id": self.path_id, "scan": self.scan,
                **self.scores.as_dict()}


def drop_repeats(path: Sequence[str]) -> list[str]:
    """Remove consecutive duplicate viewpoints, which are turns in place, not moves."""
    return [vp for i, vp in enumerate(path) if i == 0 or vp != path[i - 1]]


def path_length(distance: DistanceFn, path: Sequence[str]) -> float:
    """Sum of shortest-path distances between consecutive viewpoints (0 for one viewpoint)."""
    return float(sum(distance(a, b) for a, b in zip(path[:-1], path[1:])))


def dtw(cost: np.ndarray) -> float:
    """Dynamic time warping distance for a (prediction x reference) pairwise cost matrix."""
    rows, cols = cost.shape
    table = np.full((rows + 1, cols + 1), np.inf)
    table[0, 0] = 0.0
    for i in range(1, rows + 1):
        for j in range(1, cols + 1):
            best = min(table[i - 1, j], table[i, j - 1], table[i - 1, j - 1])
            table[i, j] = cost[i - 1, j - 1] + best
    return float(table[rows, cols])


def cls_score(cost: np.ndarray, predicted_length: float, reference_length: float,
              threshold: float = SUCCESS_DISTANCE) -> float:
    """Coverage weighted by length score (Jain et al. 2019) from the pairwise cost matrix.

    A zero-length reference matched by a zero-length prediction scores its coverage (the reference
    evaluator divides 0 by 0 there); R2R references always have length.
    """
    coverage = float(np.mean(np.exp(-cost.min(axis=0) / threshold)))
    expected = coverage * reference_length
    denominator = expected + abs(expected - predicted_length)
    length_score = expected / denominator if denominator > 0 else 1.0
    return coverage * length_score


def score_episode(distance: DistanceFn, trajectory: Sequence[str], reference: Sequence[str],
                  threshold: float = SUCCESS_DISTANCE) -> NavScores:
    """All metrics of one trajectory against its reference path (both non-empty viewpoint lists)."""
    if not trajectory or not reference:
        raise ValueError("trajectory and reference must both be non-empty")
    prediction = drop_repeats(trajectory)
    cost = np.array([[distance(p, r) for r in reference] for p in prediction], dtype=float)
    goal_distances = cost[:, -1]
    ne, oe = float(goal_distances[-1]), float(goal_distances.min())
    tl = path_length(distance, prediction)
    ideal = distance(reference[0], reference[-1])
    sr = float(ne < threshold)
    ndtw = math.exp(-dtw(cost) / (threshold * len(reference)))
    return NavScores(
        SR=sr,
        OSR=float(oe < threshold),
        SPL=sr * ideal / max(tl, ideal, 0.01),
        nDTW=ndtw,
        SDTW=sr * ndtw,
        CLS=cls_score(cost, tl, path_length(distance, reference), threshold),
        TL=tl,
        NE=ne,
        OE=oe,
    )


def aggregate(scores: Iterable[NavScores]) -> dict[str, float]:
    """Means over episodes for every metric in `METRIC_KEYS`, plus `count`."""
    rows = [s.as_dict() for s in scores]
    if not rows:
        raise ValueError("no episodes to aggregate")
    summary: dict[str, float] = {key: float(np.mean([r[key] for r in rows])) for key in METRIC_KEYS}
    summary["count"] = len(rows)
    return summary


def evaluate_trajectories(graphs: Mapping[str, NavGraph], episodes: Sequence[Episode],
                          trajectories: Mapping[str, Sequence[str]]
                          ) -> tuple[dict[str, float], list[EpisodeResult]]:
    """Validate and score submitted trajectories (instr_id -> viewpoints) against R2R episodes.

    Returns the aggregate (means and count) and the per-episode results in submission order.
    Raises `TrajectoryError` naming the instr_id for unknown ids and invalid trajectories.
    """
    by_instr = index_instructions(episodes)
    results = []
    for instr_id, trajectory in trajectories.items():
        episode = validate_trajectory(instr_id, trajectory, by_instr, graphs)
        graph = graphs[episode.scan]
        scores = score_episode(graph.distance, trajectory, episode.path)
        results.append(EpisodeResult(instr_id, episode.path_id, episode.scan, scores))
    return aggregate(r.scores for r in results), results
