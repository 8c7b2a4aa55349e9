"""Geometry follows the R2R simulator conventions (heading clockwise from +y, 36 views)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from crossmap_ros.world.geometry import (
    NUM_VIEWS,
    candidate_angle_features,
    heading_elevation,
    view_angle_features,
    view_heading_elevation,
    view_index,
)


@pytest.mark.parametrize(
    ("dst", "heading"),
    [((0, 1, 0), 0.0), ((1, 0, 0), math.pi / 2), ((0, -1, 0), math.pi), ((-1, 0, 0), 3 * math.pi / 2)],
)
def test_heading_is_clockwise_from_plus_y(dst: tuple[float, float, float], heading: float) -> None:
    h, e = heading_elevation((0, 0, 0), dst)
    assert h == pytest.approx(heading)
    assert e == pytest.approx(0.0)
    assert 0.0 <= h < 2 * math.pi


def test_elevation_uses_horizontal_distance() -> None:
    _, e = heading_elevation((1, 1, 1), (1 + 3, 1 + 4, 1 + 5))
    assert e == pytest.approx(math.atan2(5, 5))


def test_view_index_levels_and_bins() -> None:
    assert view_index(0.0, 0.0) == 12
    assert view_index(math.radians(95), 0.0) == 12 + 3
    assert view_index(math.radians(350), math.radians(-20)) == 0
    assert view_index(math.radians(45), math.radians(16)) == 24 + 2  # halves round up
    assert view_index(math.radians(60), math.radians(14.9)) == 12 + 2
    assert view_index(-math.radians(30), 0.0) == 12 + 11


def test_view_index_round_trips_view_directions() -> None:
    for i in range(NUM_VIEWS):
        assert view_index(*view_heading_elevation(i)) == i


def test_view_angle_features_relative_to_agent() -> None:
    feats = view_angle_features(math.radians(90))
    assert feats.shape == (36, 4) and feats.dtype == np.float32
    # view 12 + 3 looks at 90 degrees, level: straight ahead of an agent heading 90 degrees.
    np.testing.assert_allclose(feats[15], [1, 0, 1, 0], atol=1e-6)
    # view 0 looks at heading 0, down 30 degrees: 90 degrees to the agent's left (counter-clockwise).
    np.testing.assert_allclose(feats[0], [0, -1, math.cos(math.radians(30)), -0.5], atol=1e-6)


def test_candidate_angle_features() -> None:
    out = candidate_angle_features(math.pi / 2, [math.pi, math.pi / 2], [0.0, 0.2], [1.5, 2.0])
    assert out.shape == (2, 5) and out.dtype == np.float32
    np.testing.assert_allclose(out[0], [0, 1, 1, 0, 1.5], atol=1e-6)
    np.testing.assert_allclose(out[1], [1, 0, math.cos(0.2), math.sin(0.2), 2.0], atol=1e-6)
    assert candidate_angle_features(0.0, [], [], []).shape == (0, 5)
    with pytest.raises(ValueError, match="one length"):
        candidate_angle_features(0.0, [1.0], [], [])
