"""Connectivity-only panorama features: right sectors, documented dimension, deterministic."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from crossmap_ros.world.features import read_tsv
from crossmap_ros.world.geometry import view_index
from crossmap_ros.world.geometry_features import (
    FEATURE_NAMES,
    GEOMETRY_FEATURE_DIM,
    scan_features,
    write_geometry_features,
)
from crossmap_ros.world.graph import load_connectivity, load_scans, write_connectivity

F = {name: i for i, name in enumerate(FEATURE_NAMES)}


@pytest.fixture()
def toy_dir(tmp_path: Path) -> Path:
    # a at origin; b 3 m north (navigable); c 5 m east (visible only); d 2 m south behind a wall;
    # s 4 m west and 2.5 m up the stairs (navigable).
    positions = {"a": (0, 0, 1.5), "b": (0, 3, 1.5), "c": (5, 0, 1.5), "d": (0, -2, 1.5), "s": (-4, 0, 4.0)}
    write_connectivity(
        tmp_path / "toy_connectivity.json", positions, {v: 1.5 for v in positions},
        edges=[("a", "b"), ("a", "s")], visible=[("a", "c")],
    )
    return tmp_path


def test_sectors_of_known_geometry(toy_dir: Path) -> None:
    feats = scan_features(load_connectivity(toy_dir / "toy_connectivity.json"))["a"]
    assert feats.shape == (36, GEOMETRY_FEATURE_DIM) and feats.dtype == np.float32
    north, east, south = view_index(0, 0), view_index(math.pi / 2, 0), view_index(math.pi, 0)
    west_up = view_index(3 * math.pi / 2, math.atan2(2.5, 4))
    assert west_up == 24 + 9
    assert feats[north, F["navigable_count"]] == 1 and feats[west_up, F["navigable_count"]] == 1
    assert feats[:, F["navigable_count"]].sum() == 2
    assert feats[north, F["navigable_near"]] == pytest.approx(math.exp(-1.0))
    assert feats[west_up, F["navigable_dz"]] == pytest.approx(2.5)
    assert feats[west_up, F["visible_up"]] == pytest.approx(math.log1p(1))
    assert feats[east, F["visible_probes_4_8m"]] == pytest.approx(math.log1p(1))
    assert feats[east, F["navigable_count"]] == 0
    assert feats[south, F["occluded_same_floor"]] == pytest.approx(math.log1p(1))
    assert feats[south, F["visible_near"]] == 0
    # b's floor point (3 m north, 1.5 m down: -26.6 degrees) lies in the downward north view.
    assert feats[view_index(0, math.radians(-26.6)), F["visible_probes_2_4m"]] == pytest.approx(math.log1p(1))
    assert np.all(feats[:, F["degree"]] == np.float32(math.log1p(2)))
    assert np.all(feats[:, F["max_edge_dz"]] == pytest.approx(2.5))
    assert feats[0, F["floor_level"]] == 0 and scan_features(
        load_connectivity(toy_dir / "toy_connectivity.json"))["s"][0, F["floor_level"]] == pytest.approx(2.5 / 3)


def test_writes_deterministic_tsv(toy_dir: Path, tmp_path: Path) -> None:
    out1, out2 = tmp_path / "g1.tsv", tmp_path / "g2.tsv"
    assert write_geometry_features(toy_dir, out1, progress=False) == 5
    write_geometry_features(toy_dir, out2, progress=False)
    assert out1.read_bytes() == out2.read_bytes()
    assert read_tsv(out1).feature_dim == GEOMETRY_FEATURE_DIM


def test_real_edges_land_in_their_views(shared_data: Path) -> None:
    graphs = load_scans(shared_data / "matterport" / "connectivity", ["17DRP5sb8fy", "1LXtFkjw3qL"])
    for graph in graphs.values():
        feats = scan_features(graph)
        for vp in graph.nodes:
            assert feats[vp][:, F["navigable_count"]].sum() == len(graph.neighbors(vp))
            for nb in graph.neighbors(vp):
                heading, elevation, _ = graph.relative(vp, nb)
                assert feats[vp][view_index(heading, elevation), F["navigable_count"]] >= 1
            assert np.isfinite(feats[vp]).all()
