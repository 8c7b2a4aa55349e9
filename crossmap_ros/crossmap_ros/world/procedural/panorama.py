"""Panorama features of the procedural world: 36 views x (semantic ++ appearance) per viewpoint.

Views follow `world.geometry` (index = 12 * level + k, level 0/1/2 = -30/0/+30 degrees, heading
k * 30 degrees clockwise from +y, absolute frame). The semantic part says what a camera in that
direction would see, with walls occluding (rays and sight lines stop at walls, pass door gaps):

  [0:15)   room types along the view's rays (fraction of distance-weighted samples; the down and
           up views see the floor/ceiling nearby, the level view sees far)
  [15:57)  object categories (distance-, size-, heading- and elevation-weighted, squashed to [0,1))
  57 stairs up, 58 stairs down (stair points above / below the camera in that direction)
  59 doorway (a door gap in the direction), 60 free depth, 61 exterior wall (window light)

The appearance part stands in for CNN features: tanh of a fixed random projection of the
semantics plus a per-house style vector plus noise, so it is informative but not symbolic.
"""

from __future__ import annotations

import math

import numpy as np

from crossmap_ros.world.geometry import HEADINGS_PER_LEVEL, LEVEL_ELEVATIONS, NUM_VIEWS, VIEW_STEP
from crossmap_ros.world.procedural.catalog import CATEGORIES, CATEGORY_INDEX, ROOM_INDEX, ROOM_TYPES
from crossmap_ros.world.procedural.layout import Layout
from crossmap_ros.world.procedural.objects import PlacedObject
from crossmap_ros.world.procedural.viewpoints import Viewpoint
from crossmap_ros.world.procedural.visibility import clear, point_rooms, ray_hits

CUES = ("stairs up", "stairs down", "doorway", "depth", "exterior")
SEMANTIC_DIM = len(ROOM_TYPES) + len(CATEGORIES) + len(CUES)
APPEARANCE_DIM = 128 - SEMANTIC_DIM
FEATURE_DIM = SEMANTIC_DIM + APPEARANCE_DIM
OBJECT_OFFSET = len(ROOM_TYPES)
CUE_OFFSET = OBJECT_OFFSET + len(CATEGORIES)
PROJECTION_SEED = 20240611
"""Seed of the appearance projection: fixed, so every world shares one 'camera'."""

MAX_RANGE = 12.0
SUB_RAYS = np.radians([-12.0, -6.0, 0.0, 6.0, 12.0])
SAMPLES = np.arange(0.25, MAX_RANGE, 0.25)
NEAR_VIEW = 5.6  # beyond this the tilted views see no floor/ceiling
_HEADINGS = np.arange(HEADINGS_PER_LEVEL) * VIEW_STEP
_LEVELS = np.array(LEVEL_ELEVATIONS)
_RAY_HEADINGS = (_HEADINGS[:, None] + SUB_RAYS[None, :]).ravel()
_RAY_DIRS = np.stack([np.sin(_RAY_HEADINGS), np.cos(_RAY_HEADINGS)], axis=1)


def _per_heading(values: np.ndarray) -> np.ndarray:
    """Mean of per-ray values over the sub-rays of each of the 12 headings."""
    return values.reshape(HEADINGS_PER_LEVEL, -1).mean(axis=1)


def _angle_kernels(heading: np.ndarray, elevation: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Triangular weights (12, K) over heading bins and (3, K) over levels, 30 degrees wide."""
    dh = np.angle(np.exp(1j * (heading[None, :] - _HEADINGS[:, None])))
    hk = np.clip(1.0 - np.abs(dh) / VIEW_STEP, 0.0, None)
    e = np.clip(elevation, _LEVELS[0], _LEVELS[-1])
    ek = np.clip(1.0 - np.abs(e[None, :] - _LEVELS[:, None]) / VIEW_STEP, 0.0, None)
    return hk, ek


def _directional(origin: np.ndarray, points: np.ndarray, weights: np.ndarray, walls: np.ndarray) -> np.ndarray:
    """(12, 3, K) visibility-weighted view responses to K points seen from `origin` (3-D)."""
    if len(points) == 0:
        return np.zeros((HEADINGS_PER_LEVEL, 3, 0))
    delta = points - origin
    flat = np.hypot(delta[:, 0], delta[:, 1])
    seen = clear(np.repeat(origin[None, :2], len(points), axis=0), points[:, :2], walls)
    heading = np.arctan2(delta[:, 0], delta[:, 1])
    elevation = np.arctan2(delta[:, 2], np.maximum(flat, 0.3))
    hk, ek = _angle_kernels(heading, elevation)
    w = weights * seen * np.exp(-np.hypot(flat, delta[:, 2]) / 4.0)
    return hk[:, None, :] * ek[None, :, :] * w[None, None, :]


class PanoramaRenderer:
    """Computes the semantic panorama of any viewpoint of one house."""

    def __init__(self, layout: Layout, objects: list[PlacedObject], viewpoints: list[Viewpoint]) -> None:
        self.layout = layout
        self.walls = {f: np.array([[*w.a, *w.b] for w in layout.walls if w.floor == f]).reshape(-1, 4)
                      for f in range(layout.floors)}
        self.exterior = {f: np.array([w.exterior for w in layout.walls if w.floor == f], dtype=bool)
                         for f in range(layout.floors)}
        self.doors = {f: np.array([[*d.a, *d.b] for d in layout.doors if d.floor == f]).reshape(-1, 4)
                      for f in range(layout.floors)}
        self.rects = {f: np.array([r.rect for r in layout.rooms_on(f)]).reshape(-1, 4) for f in range(layout.floors)}
        self.room_types = {f: np.array([ROOM_INDEX[r.type] for r in layout.rooms_on(f)]) for f in range(layout.floors)}
        self.objects = {f: [o for o in objects if o.floor == f] for f in range(layout.floors)}
        stairs = np.array([v.position for v in viewpoints if layout.rooms[v.room].type == "stairs"]).reshape(-1, 3)
        self.stair_points = np.concatenate([stairs, (stairs[1:] + stairs[:-1]) / 2]) if len(stairs) else stairs

    def semantic(self, vp: Viewpoint) -> np.ndarray:
        """(36, SEMANTIC_DIM) float32 semantic features of one viewpoint."""
        origin = np.array(vp.position, dtype=np.float64)
        walls = self.walls[vp.floor]
        out = np.zeros((3, HEADINGS_PER_LEVEL, SEMANTIC_DIM))
        t_wall, exterior = self._cast(origin, walls, self.exterior[vp.floor])
        out[:, :, :OBJECT_OFFSET] = self._rooms(origin, t_wall, vp.floor)
        out[:, :, OBJECT_OFFSET:CUE_OFFSET] = self._objects(origin, vp.floor, walls)
        out[:, :, CUE_OFFSET:CUE_OFFSET + 2] = self._stairs(origin, walls)
        door_hits = ray_hits(origin, _RAY_DIRS, self.doors[vp.floor], MAX_RANGE).min(axis=1, initial=np.inf)
        seen = np.where(door_hits < t_wall, np.exp(-door_hits / 4.0), 0.0)
        tilt = np.array([0.5, 1.0, 0.5])[:, None]
        out[:, :, CUE_OFFSET + 2] = tilt * _per_heading(seen)[None, :]
        out[1, :, CUE_OFFSET + 3] = _per_heading(t_wall) / MAX_RANGE
        out[[0, 2], :, CUE_OFFSET + 3] = _per_heading(np.minimum(t_wall, NEAR_VIEW / 2)) / (NEAR_VIEW / 2)
        out[:, :, CUE_OFFSET + 4] = tilt * _per_heading(exterior * np.exp(-t_wall / 6.0))[None, :]
        return out.reshape(NUM_VIEWS, SEMANTIC_DIM).astype(np.float32)

    def _cast(self, origin: np.ndarray, walls: np.ndarray, exterior: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Distance to the first wall along each ray and whether that wall is exterior."""
        hits = ray_hits(origin, _RAY_DIRS, walls, MAX_RANGE)
        if hits.shape[1] == 0:
            return np.full(len(_RAY_DIRS), MAX_RANGE), np.zeros(len(_RAY_DIRS))
        first = hits.argmin(axis=1)
        t = hits[np.arange(len(first)), first]
        return np.minimum(t, MAX_RANGE), (exterior[first] & np.isfinite(t)).astype(np.float64)

    def _rooms(self, origin: np.ndarray, t_wall: np.ndarray, floor: int) -> np.ndarray:
        """(3, 12, 15) share of each room type among the samples each view sees."""
        pts = origin[None, None, :2] + _RAY_DIRS[:, None, :] * SAMPLES[None, :, None]
        inside = point_rooms(pts.reshape(-1, 2), self.rects[floor]).reshape(len(_RAY_DIRS), len(SAMPLES))
        valid = (SAMPLES[None, :] < t_wall[:, None]) & (inside >= 0)
        codes = np.where(inside >= 0, self.room_types[floor][np.maximum(inside, 0)], 0)
        level_w = np.exp(-SAMPLES / 5.0)
        tilt_w = np.exp(-SAMPLES / 2.5) * (SAMPLES < NEAR_VIEW)
        heading_of = np.repeat(np.arange(HEADINGS_PER_LEVEL), len(SUB_RAYS))[:, None] * np.ones_like(codes)
        out = np.zeros((3, HEADINGS_PER_LEVEL, len(ROOM_TYPES)))
        for level, w in ((0, tilt_w), (1, level_w), (2, tilt_w)):
            weights = np.broadcast_to(w[None, :], codes.shape) * valid
            np.add.at(out[level], (heading_of.ravel(), codes.ravel()), weights.ravel())
        total = out.sum(axis=2, keepdims=True)
        return np.divide(out, total, out=np.zeros_like(out), where=total > 0)

    def _objects(self, origin: np.ndarray, floor: int, walls: np.ndarray) -> np.ndarray:
        """(3, 12, C) squashed visibility of each object category per view."""
        objs = self.objects[floor]
        out = np.zeros((3, HEADINGS_PER_LEVEL, len(CATEGORIES)))
        if not objs:
            return out
        pos = np.array([o.position for o in objs])
        size = np.array([math.sqrt(o.size[0] * o.size[1]) for o in objs])
        resp = _directional(origin, pos, np.clip(size, 0.4, 1.5), walls)  # (12, 3, K)
        onehot = np.zeros((len(objs), len(CATEGORIES)))
        onehot[np.arange(len(objs)), [CATEGORY_INDEX[o.category] for o in objs]] = 1.0
        out[:] = np.einsum("hlk,kc->lhc", resp, onehot)
        return 1.0 - np.exp(-2.0 * out)

    def _stairs(self, origin: np.ndarray, walls: np.ndarray) -> np.ndarray:
        """(3, 12, 2) squashed 'stairs up' and 'stairs down' per view."""
        out = np.zeros((3, HEADINGS_PER_LEVEL, 2))
        pts = self.stair_points
        if len(pts) == 0:
            return out
        dz = pts[:, 2] - origin[2]
        keep = (np.abs(dz) > 0.4) & (np.abs(dz) <= self.layout.floor_height + 0.1)
        resp = _directional(origin, pts[keep], np.ones(int(keep.sum())), walls)
        up = dz[keep] > 0
        out[:, :, 0] = resp[:, :, up].sum(axis=2).T
        out[:, :, 1] = resp[:, :, ~up].sum(axis=2).T
        return 1.0 - np.exp(-1.5 * out)


def appearance_projection() -> np.ndarray:
    """The fixed (SEMANTIC_DIM, APPEARANCE_DIM) projection shared by every world."""
    return np.random.default_rng(PROJECTION_SEED).normal(0.0, 0.6, (SEMANTIC_DIM, APPEARANCE_DIM))


def panoramas(semantic: np.ndarray, rng: np.random.Generator, projection: np.ndarray) -> np.ndarray:
    """(N, 36, FEATURE_DIM) features of one house: semantics ++ styled, noisy appearance."""
    style = rng.normal(0.0, 0.5, APPEARANCE_DIM)
    noise = rng.normal(0.0, 0.15, semantic.shape[:2] + (APPEARANCE_DIM,))
    look = np.tanh(semantic @ projection + style + noise)
    return np.concatenate([semantic, look], axis=2).astype(np.float32)

