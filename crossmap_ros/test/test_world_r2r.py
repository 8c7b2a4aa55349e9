"""R2R episodes: schema checks, validation against graphs, real-data distances, expansion."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from crossmap_ros.world.graph import NavGraph, load_connectivity, load_scans, write_connectivity
from crossmap_ros.world.r2r import (
    Episode,
    R2RFormatError,
    expand_instructions,
    load_r2r,
    save_r2r,
    validate,
)


@pytest.fixture()
def toy(tmp_path: Path) -> dict[str, NavGraph]:
    path = tmp_path / "toy_connectivity.json"
    positions = {"a": (0, 0, 0), "b": (3, 4, 0), "c": (3, 0, 0)}
    write_connectivity(path, positions, {v: 1.5 for v in positions}, [("a", "b"), ("b", "c")])
    return {"toy": load_connectivity(path)}


def _episode(**changes: object) -> dict:
    item = {"distance": 9.0, "scan": "toy", "path_id": 7, "path": ["a", "b", "c"], "heading": 1.0,
            "instructions": ["go to b", "then c"], "extra_field": {"kept": True}}
    item.update(changes)
    return item


def test_round_trip_keeps_extras(tmp_path: Path, toy: dict[str, NavGraph]) -> None:
    src = tmp_path / "R2R_x.json"
    src.write_text(json.dumps([_episode(), _episode(path_id=8, instructions=[])]))
    episodes = load_r2r(src, toy, distance_tolerance=0.01)
    assert episodes[0].extras == {"extra_field": {"kept": True}}
    out = tmp_path / "out.json"
    save_r2r(out, episodes)
    assert json.loads(out.read_text()) == json.loads(src.read_text())
    items = expand_instructions(episodes)
    assert [i.instr_id for i in items] == ["7_0", "7_1"]
    assert items[1].instruction == "then c" and items[1].episode is episodes[0]


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"path": ["a", "c"]}, "path_id 7: step 0 a -> c is not an edge of scan toy"),
        ({"scan": "other"}, "path_id 7: unknown scan other"),
        ({"path": ["a", "zz"]}, "path_id 7: viewpoint zz is not in scan toy"),
        ({"distance": 8.0}, "path_id 7: distance 8.000 differs from the path length 9.000"),
    ],
)
def test_validation_errors(tmp_path: Path, toy: dict[str, NavGraph], changes: dict, message: str) -> None:
    src = tmp_path / "R2R_bad.json"
    src.write_text(json.dumps([_episode(**changes)]))
    with pytest.raises(R2RFormatError, match=f"R2R_bad.json: {message}"):
        load_r2r(src, toy, distance_tolerance=0.01)


@pytest.mark.parametrize(
    ("item", "message"),
    [
        ({k: v for k, v in _episode().items() if k != "heading"}, r"path_id 7: missing field\(s\) \['heading'\]"),
        (_episode(path=[]), "path_id 7: 'path' must be a non-empty list"),
        (_episode(heading="north"), "path_id 7: 'heading' must be a finite number"),
        (_episode(instructions="go"), "path_id 7: 'instructions' must be a list of strings"),
    ],
)
def test_schema_errors(tmp_path: Path, item: dict, message: str) -> None:
    src = tmp_path / "R2R_bad.json"
    src.write_text(json.dumps([item]))
    with pytest.raises(R2RFormatError, match=message):
        load_r2r(src)


def test_duplicate_path_id(tmp_path: Path) -> None:
    src = tmp_path / "R2R_dup.json"
    src.write_text(json.dumps([_episode(), _episode()]))
    with pytest.raises(R2RFormatError, match="path_id 7: duplicate path_id"):
        load_r2r(src)


def test_validate_in_memory(toy: dict[str, NavGraph]) -> None:
    validate([Episode(1, "toy", ["c", "b"], 0.0, 4.0, [])], toy)


def test_real_r2r_distances_match_paths(shared_data: Path) -> None:
    graphs = load_scans(shared_data / "matterport" / "connectivity")
    counts = {}
    for split in ("train", "val_seen", "val_unseen"):
        episodes = load_r2r(shared_data / "r2r" / f"R2R_{split}.json", graphs, distance_tolerance=0.01)
        counts[split] = (len(episodes), len(expand_instructions(episodes)))
    assert counts == {"train": (4675, 14039), "val_seen": (340, 1021), "val_unseen": (783, 2349)}

