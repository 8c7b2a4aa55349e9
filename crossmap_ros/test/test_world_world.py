"""World directories and worlds assembled from real data in place."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from crossmap_ros.world.features import FeatureFormatError, write_tsv
from crossmap_ros.world.graph import write_connectivity
from crossmap_ros.world.r2r import Episode, R2RFormatError, save_r2r
from crossmap_ros.world.world import World


def _make_world(root: Path, feature_dim: int = 3) -> None:
    positions = {"a": (0, 0, 0), "b": (0, 2, 0)}
    write_connectivity(root / "connectivity" / "h0_connectivity.json", positions, {"a": 1.5, "b": 1.5}, [("a", "b")])
    (root / "connectivity" / "scans.txt").write_text("h0\n")
    save_r2r(root / "r2r" / "R2R_train.json", [Episode(1, "h0", ["a", "b"], 0.0, 2.0, ["walk ahead"])])
    save_r2r(root / "r2r" / "R2R_aug.json", [Episode(2, "h0", ["b", "a"], 0.0, 2.0, [])])
    (root / "r2r" / "scans_train.txt").write_text("h0\n")
    (root / "r2r" / "scans_test.txt").write_text("h0\n")
    write_tsv(root / "features" / "panorama.tsv", {("h0", v): np.zeros((36, 3), np.float32) for v in positions})
    meta = {"name": "toy", "kind": "procedural", "seed": 0, "feature_dim": feature_dim,
            "semantic_dim": 0, "features": "features/panorama.tsv"}
    (root / "world.json").write_text(json.dumps(meta))


def test_load_world_directory(tmp_path: Path) -> None:
    _make_world(tmp_path)
    world = World.load(tmp_path)
    assert list(world.graphs) == ["h0"] and world.feature_dim == 3
    assert sorted(world.splits) == ["aug", "train"]
    assert world.split("train")[0].instructions == ["walk ahead"]
    assert world.split_scans == {"test": ["h0"], "train": ["h0"]}
    assert world.features.get("h0", "b").shape == (36, 3)
    assert world.meta["kind"] == "procedural"
    with pytest.raises(KeyError, match=r"no split 'val_seen' \(have \['aug', 'train'\]\)"):
        world.split("val_seen")


def test_world_errors(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match="no world.json"):
        World.load(tmp_path)
    _make_world(tmp_path, feature_dim=5)
    with pytest.raises(FeatureFormatError, match="feature_dim 5 but .*panorama.tsv has 3"):
        World.load(tmp_path)
    save_r2r(tmp_path / "r2r" / "R2R_val_seen.json", [Episode(9, "h0", ["a", "zz"], 0.0, 2.0, ["x"])])
    with pytest.raises(R2RFormatError, match="R2R_val_seen.json: path_id 9: viewpoint zz is not in scan h0"):
        World.from_parts(tmp_path / "connectivity", tmp_path / "r2r")


def test_from_parts_real_data(shared_data: Path) -> None:
    world = World.from_parts(shared_data / "matterport" / "connectivity", shared_data / "r2r")
    assert {k: len(v) for k, v in world.splits.items()} == {"train": 4675, "val_seen": 340, "val_unseen": 783}
    assert len(world.split_scans["test"]) == 18 and world.features is None
    assert world.meta["kind"] == "matterport"


def _three_scans(root: Path) -> World:
    """h0 {a, b} and h1 {a, c} share the id a (ids are unique per scan only); h2 {x, y}."""
    from crossmap_ros.world.graph import load_scans

    for scan, (first, second) in {"h0": ("a", "b"), "h1": ("a", "c"), "h2": ("x", "y")}.items():
        write_connectivity(root / f"{scan}_connectivity.json", {first: (0, 0, 0), second: (0, 2, 0)},
                           {first: 1.5, second: 1.5}, [(first, second)])
    return World(load_scans(root), None, {})


def test_scan_of_is_the_one_scan_holding_every_node(tmp_path: Path) -> None:
    world = _three_scans(tmp_path)
    assert world.scan_of(["a", "b"]) == "h0"  # a is in two scans; only h0 holds the whole path
    assert world.scan_of(["c", "a"]) == "h1"
    assert world.scan_of(("x", "y", "x")) == "h2"


@pytest.mark.parametrize(("path", "message"), [
    (["a"], r"path \['a'\] is in several scans \['h0', 'h1'\]: say which"),
    (["a", "zz", "qq"], r"no scan holds every node of path \['a', 'zz', 'qq'\]: unknown node id 'zz' and 1 more"),
    (["b", "zz"], r"no scan holds every node of path \['b', 'zz'\]: unknown node id 'zz'$"),
    (["b", "c"], r"no scan holds every node of path \['b', 'c'\]: its nodes are in different scans"),
    ([], "an empty path is in no scan"),
])
def test_scan_of_errors_name_the_path(tmp_path: Path, path: list[str], message: str) -> None:
    with pytest.raises(ValueError, match=message):
        _three_scans(tmp_path).scan_of(path)
