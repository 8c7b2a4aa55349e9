"""What a path node looks like all around, for a speaker that names rooms and objects at the goal.

The CMT's action tokens (and so o_a) carry one view per move: the view toward the edge taken. The
goal, where an instruction names its room and the object to stop by, has no move and so no view.
A node's scene is the mean of its 36 view features (how much of each room type and object is in
view) beside their max (what is in view at all, however small); the speaker appends it to the
token of that node when its config has a scene_dim (SpeakerConfig.scene_dim).
"""

from __future__ import annotations

import numpy as np


def scene_dim(feature_dim: int) -> int:
    return 2 * feature_dim


def node_scene(views: np.ndarray) -> np.ndarray:
    """(..., 36, F) view features -> (..., 2F) float32 [mean over views ++ max over views]."""
    views = np.asarray(views, dtype=np.float32)
    return np.concatenate([views.mean(axis=-2), views.max(axis=-2)], axis=-1)
