"""Vectorised 2-D line-of-sight: which segments cross which walls, and where rays hit them.

Walls are an (M, 4) array of [x0, y0, x1, y1]; everything is per floor, since floors are
separated by slabs and only the stairs (handled explicitly) join them.
"""

from __future__ import annotations

import numpy as np

EPS = 1e-9


def _cross(ax: np.ndarray, ay: np.ndarray, bx: np.ndarray, by: np.ndarray) -> np.ndarray:
    return ax * by - ay * bx


def crossings(starts: np.ndarray, ends: np.ndarray, walls: np.ndarray, margin: float = 1e-6) -> np.ndarray:
    """(N, M) bool: segment starts[i]->ends[i] properly crosses wall j (touching ends excluded).

    `margin` is a fraction of each segment kept free at both ends, so a viewpoint standing
    exactly on a wall line is not blocked by that wall.
    """
    starts = np.asarray(starts, dtype=np.float64).reshape(-1, 2)
    ends = np.asarray(ends, dtype=np.float64).reshape(-1, 2)
    walls = np.asarray(walls, dtype=np.float64).reshape(-1, 4)
    if len(walls) == 0 or len(starts) == 0:
        return np.zeros((len(starts), len(walls)), dtype=bool)
    p = starts[:, None, :]
    r = (ends - starts)[:, None, :]
    q = walls[None, :, :2]
    s = walls[None, :, 2:] - walls[None, :, :2]
    denom = _cross(r[..., 0], r[..., 1], s[..., 0], s[..., 1])
    qp = q - p
    with np.errstate(divide="ignore", invalid="ignore"):
        t = _cross(qp[..., 0], qp[..., 1], s[..., 0], s[..., 1]) / denom
        u = _cross(qp[..., 0], qp[..., 1], r[..., 0], r[..., 1]) / denom
    ok = np.abs(denom) > EPS
    return ok & (t > margin) & (t < 1.0 - margin) & (u >= -1e-9) & (u <= 1.0 + 1e-9)


def clear(starts: np.ndarray, ends: np.ndarray, walls: np.ndarray) -> np.ndarray:
    """(N,) bool: no wall blocks the segment starts[i]->ends[i]."""
    return ~crossings(starts, ends, walls).any(axis=1)


def ray_hits(origin: np.ndarray, directions: np.ndarray, segments: np.ndarray, max_range: float) -> np.ndarray:
    """(R, M) distance along each unit ray to each segment (inf where it misses or beyond range)."""
    origin = np.asarray(origin, dtype=np.float64)[:2]
    d = np.asarray(directions, dtype=np.float64).reshape(-1, 2)[:, None, :]
    segments = np.asarray(segments, dtype=np.float64).reshape(-1, 4)
    out = np.full((d.shape[0], len(segments)), np.inf)
    if len(segments) == 0:
        return out
    q = segments[None, :, :2]
    s = segments[None, :, 2:] - segments[None, :, :2]
    denom = _cross(d[..., 0], d[..., 1], s[..., 0], s[..., 1])
    qp = q - origin
    with np.errstate(divide="ignore", invalid="ignore"):
        t = _cross(qp[..., 0], qp[..., 1], s[..., 0], s[..., 1]) / denom
        u = _cross(qp[..., 0], qp[..., 1], d[..., 0], d[..., 1]) / denom
    hit = (np.abs(denom) > EPS) & (t > 1e-6) & (t <= max_range) & (u >= 0.0) & (u <= 1.0)
    out[hit] = t[hit]
    return out


def point_rooms(points: np.ndarray, rects: np.ndarray) -> np.ndarray:
    """(N,) index of the first rect [x0, y0, x1, y1] containing each point, -1 outside all."""
    points = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    rects = np.asarray(rects, dtype=np.float64).reshape(-1, 4)
    inside = (
        (points[:, None, 0] >= rects[None, :, 0]) & (points[:, None, 0] <= rects[None, :, 2])
        & (points[:, None, 1] >= rects[None, :, 1]) & (points[:, None, 1] <= rects[None, :, 3])
    )
    first = np.argmax(inside, axis=1)
    return np.where(inside.any(axis=1), first, -1)
