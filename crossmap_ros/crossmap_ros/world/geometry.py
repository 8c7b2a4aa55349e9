"""R2R simulator geometry: headings, elevations, the 36-view panorama and angle features.

Conventions (Matterport3D simulator): positions in metres with z up; heading is measured in
radians clockwise from +y, in [0, 2*pi); elevation is positive upward. The panorama has 36 views,
`index = 12 * level + k`, level 0/1/2 looking at elevation -30/0/+30 degrees and k looking at
absolute heading k * 30 degrees.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

NUM_VIEWS = 36
HEADINGS_PER_LEVEL = 12
VIEW_STEP = math.radians(30.0)
LEVEL_ELEVATIONS = (-VIEW_STEP, 0.0, VIEW_STEP)
"""Elevation (radians) of the camera for levels 0, 1, 2."""
LEVEL_BOUNDARY = math.radians(15.0)
"""Elevations below -15 degrees fall in level 0, above +15 degrees in level 2."""
TWO_PI = 2.0 * math.pi


def heading_elevation(src: Sequence[float], dst: Sequence[float]) -> tuple[float, float]:
    """Heading (clockwise from +y, [0, 2pi)) and elevation of the ray from `src` to `dst`."""
    dx, dy, dz = (float(dst[i]) - float(src[i]) for i in range(3))
    heading = math.atan2(dx, dy) % TWO_PI
    elevation = math.atan2(dz, math.hypot(dx, dy))
    return heading, elevation


def view_level(elevation: float) -> int:
    """Panorama level (0 down, 1 level, 2 up) nearest to `elevation` radians."""
    if elevation < -LEVEL_BOUNDARY:
        return 0
    if elevation > LEVEL_BOUNDARY:
        return 2
    return 1


def heading_bin(heading: float) -> int:
    """Index k (0..11) of the 30-degree heading bin nearest to `heading` radians (halves round up)."""
    return int(math.floor((heading % TWO_PI) / VIEW_STEP + 0.5)) % HEADINGS_PER_LEVEL


def view_index(heading: float, elevation: float) -> int:
    """Index (0..35) of the panorama view that looks toward (heading, elevation)."""
    return HEADINGS_PER_LEVEL * view_level(elevation) + heading_bin(heading)


def view_heading_elevation(index: int) -> tuple[float, float]:
    """Absolute (heading, elevation) in radians at which view `index` looks."""
    if not 0 <= index < NUM_VIEWS:
        raise ValueError(f"view index {index} outside 0..{NUM_VIEWS - 1}")
    level, k = divmod(index, HEADINGS_PER_LEVEL)
    return k * VIEW_STEP, LEVEL_ELEVATIONS[level]


_VIEW_HEADINGS = np.array([view_heading_elevation(i)[0] for i in range(NUM_VIEWS)])
_VIEW_ELEVATIONS = np.array([view_heading_elevation(i)[1] for i in range(NUM_VIEWS)])


def view_angle_features(agent_heading: float) -> np.ndarray:
    """(36, 4) float32 [cos th, sin th, cos ph, sin ph] of each view relative to the agent.

    th = view heading - agent heading (clockwise positive); ph = the view's elevation (the robot
    camera is level, as in the R2R agents that compute these features).
    """
    rel = _VIEW_HEADINGS - float(agent_heading)
    return np.stack(
        [np.cos(rel), np.sin(rel), np.cos(_VIEW_ELEVATIONS), np.sin(_VIEW_ELEVATIONS)], axis=1
    ).astype(np.float32)


def candidate_angle_features(
    agent_heading: float,
    headings: Sequence[float],
    elevations: Sequence[float],
    distances: Sequence[float],
) -> np.ndarray:
    """(C, 5) float32 [cos th, sin th, cos ph, sin ph, distance] for C candidate edges.

    `headings` and `elevations` are the absolute directions of the edges (e.g. from
    `NavGraph.relative`); th is taken relative to `agent_heading`.
    """
    rel = np.asarray(headings, dtype=np.float64) - float(agent_heading)
    elev = np.asarray(elevations, dtype=np.float64)
    dist = np.asarray(distances, dtype=np.float64)
    if not rel.shape == elev.shape == dist.shape or rel.ndim != 1:
        raise ValueError(
            f"headings, elevations, distances must be 1-D of one length, got "
            f"{rel.shape}, {elev.shape}, {dist.shape}"
        )
    out = np.stack([np.cos(rel), np.sin(rel), np.cos(elev), np.sin(elev), dist], axis=1)
    return out.astype(np.float32).reshape(len(rel), 5)


def view_indices(headings: np.ndarray, elevations: np.ndarray) -> np.ndarray:
    """Vectorised `view_index` over arrays of headings and elevations (same rounding)."""
    level = np.where(elevations < -LEVEL_BOUNDARY, 0, np.where(elevations > LEVEL_BOUNDARY, 2, 1))
    k = np.floor(np.mod(headings, TWO_PI) / VIEW_STEP + 0.5).astype(np.int64) % HEADINGS_PER_LEVEL
    return HEADINGS_PER_LEVEL * level + k
