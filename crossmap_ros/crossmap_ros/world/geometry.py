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
import numpy.typing as npt

NUM_VIEWS = 36
"""Views per panorama; every package reads it from here."""
VIEW_ANGLE_DIM = 4
"""[cos th, sin th, cos ph, sin ph] of a view relative to the agent."""
EDGE_ANGLE_DIM = 5
"""[cos th, sin th, cos ph, sin ph, distance] of a candidate edge (and of an action token)."""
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


_LEVEL_HEADINGS = np.array([view_heading_elevation(k)[0] for k in range(HEADINGS_PER_LEVEL)])
"""The 12 absolute view headings, shared by the three levels."""
_LEVEL_ELEVATION_FEATURES = np.stack(
    [np.cos(LEVEL_ELEVATIONS), np.sin(LEVEL_ELEVATIONS)], axis=1
).astype(np.float32)[:, None, :]
"""(3, 1, 2) [cos ph, sin ph] of each level: the camera is level, so they ignore the agent."""


def view_angle_features_batch(agent_headings: npt.ArrayLike) -> np.ndarray:
    """(K, 36, 4) float32 `view_angle_features` of K agent headings in one call.

    The one encoding of the panorama's angles: the batched training env, the robot's step (K = 1)
    and the tests all read it, so the policy sees the same numbers in training and on the robot.
    """
    h = np.asarray(agent_headings, dtype=np.float64)
    if h.ndim != 1:
        raise ValueError(f"agent_headings must be 1-D, got shape {h.shape}")
    rel = _LEVEL_HEADINGS - h[:, None]  # (K, 12)
    out = np.empty((len(h), len(LEVEL_ELEVATIONS), HEADINGS_PER_LEVEL, VIEW_ANGLE_DIM), np.float32)
    out[..., 0] = np.cos(rel)[:, None, :]
    out[..., 1] = np.sin(rel)[:, None, :]
    out[..., 2:] = _LEVEL_ELEVATION_FEATURES
    return out.reshape(len(h), NUM_VIEWS, VIEW_ANGLE_DIM)


def view_angle_features(agent_heading: float) -> np.ndarray:
    """(36, 4) float32 [cos th, sin th, cos ph, sin ph] of each view relative to the agent.

    th = view heading - agent heading (clockwise positive); ph = the view's elevation (the robot
    camera is level, as in the R2R agents that compute these features).
    """
    return view_angle_features_batch([float(agent_heading)])[0]


def candidate_angle_features_batch(
    agent_headings: npt.ArrayLike,
    headings: npt.ArrayLike,
    elevations: npt.ArrayLike,
    distances: npt.ArrayLike,
) -> np.ndarray:
    """(K, C, 5) float32 `candidate_angle_features` of K agents with C edges each, in one call.

    `agent_headings` is (K,); the edge arrays are (K, C). The one encoding of candidate edges
    (and so of action tokens): the batched env, the robot's step and the speaker's path tokens.
    Computed in float64 whatever the input precision, then rounded once to float32.
    """
    agent = np.asarray(agent_headings, dtype=np.float64)
    heading = np.asarray(headings, dtype=np.float64)
    elev = np.asarray(elevations, dtype=np.float64)
    dist = np.asarray(distances, dtype=np.float64)
    if not heading.shape == elev.shape == dist.shape or heading.ndim != 2 or agent.shape != heading.shape[:1]:
        raise ValueError(
            f"agent_headings must be (K,) and headings, elevations, distances (K, C), got "
            f"{agent.shape}, {heading.shape}, {elev.shape}, {dist.shape}"
        )
    rel = heading - agent[:, None]
    out = np.empty(heading.shape + (EDGE_ANGLE_DIM,), np.float32)
    out[..., 0] = np.cos(rel)
    out[..., 1] = np.sin(rel)
    out[..., 2] = np.cos(elev)
    out[..., 3] = np.sin(elev)
    out[..., 4] = dist
    return out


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
    rows = [np.asarray(x, dtype=np.float64) for x in (headings, elevations, distances)]
    if not rows[0].shape == rows[1].shape == rows[2].shape or rows[0].ndim != 1:
        raise ValueError(
            f"headings, elevations, distances must be 1-D of one length, got "
            f"{rows[0].shape}, {rows[1].shape}, {rows[2].shape}"
        )
    return candidate_angle_features_batch([float(agent_heading)], *(r[None] for r in rows))[0]


def view_indices(headings: np.ndarray, elevations: np.ndarray) -> np.ndarray:
    """Vectorised `view_index` over arrays of headings and elevations (same rounding)."""
    level = np.where(elevations < -LEVEL_BOUNDARY, 0, np.where(elevations > LEVEL_BOUNDARY, 2, 1))
    k = np.floor(np.mod(headings, TWO_PI) / VIEW_STEP + 0.5).astype(np.int64) % HEADINGS_PER_LEVEL
    return HEADINGS_PER_LEVEL * level + k
