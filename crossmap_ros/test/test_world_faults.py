"""Partial worlds (issue 16, item 5): refused at load with the file and the problem; `world make`
replaces a world atomically; output paths are checked before the work."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from train_worlds import make_grid_world

from crossmap_ros.cli import main
from crossmap_ros.outputs import OutputPathError
from crossmap_ros.world.features import FeatureFormatError
from crossmap_ros.world.procedural import generate, generate_world
from crossmap_ros.world.world import IncompleteWorldError, World, feature_file_record

KW = dict(seed=3, houses=2, paths_per_house=4, val_seen_per_house=1, aug_factor=1, progress=False)


def _cut_last_row(path: Path) -> None:
    lines = path.read_bytes().splitlines(keepends=True)
    path.write_bytes(b"".join(lines[:-1]))


def _files(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


def test_tsv_cut_at_a_row_boundary_is_refused(tmp_path: Path) -> None:
    world = make_grid_world(tmp_path / "w")
    _cut_last_row(world / "features" / "panorama.tsv")
    with pytest.raises(IncompleteWorldError, match=r"panorama\.tsv: no features for 1 of 36 viewpoints \(first: scan g3"):
        World.load(world)


def test_row_count_and_size_recorded_in_world_json(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    world = make_grid_world(tmp_path / "w")
    features = world / "features" / "panorama.tsv"
    meta = json.loads((world / "world.json").read_text())
    meta.update(feature_file_record(features, 36))
    (world / "world.json").write_text(json.dumps(meta))
    assert main(["world", "stats", "--world", str(world)]) == 0
    capsys.readouterr()
    _cut_last_row(features)
    assert main(["world", "stats", "--world", str(world)]) == 2  # no features read, still refused
    err = capsys.readouterr().err
    assert "panorama.tsv" in err and "bytes but" in err and "world.json records" in err
    meta.pop("feature_bytes")
    (world / "world.json").write_text(json.dumps(meta))
    with pytest.raises(IncompleteWorldError, match="35 feature rows but .*world.json records 36"):
        World.load(world)


def test_missing_feature_file_is_named(tmp_path: Path) -> None:
    world = make_grid_world(tmp_path / "w")
    (world / "features" / "panorama.tsv").unlink()
    with pytest.raises(FeatureFormatError, match=r"its feature file .*panorama\.tsv is missing"):
        World.load(world, with_features=False)


def test_generated_world_records_its_feature_file(tmp_path: Path) -> None:
    summary = generate_world(tmp_path / "w", **KW)
    meta = json.loads((summary.root / "world.json").read_text())
    assert meta["feature_rows"] == summary.viewpoints
    assert meta["feature_bytes"] == (summary.root / "features" / "panorama.tsv").stat().st_size


def test_interrupted_make_leaves_the_old_world_whole(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    out = tmp_path / "w"
    generate_world(out, **KW)
    before = _files(out)
    real_write_tsv = generate.write_tsv

    def write_half_then_die(path: Path, features: list) -> int:
        real_write_tsv(path, features[: len(features) // 2])
        raise KeyboardInterrupt

    monkeypatch.setattr(generate, "write_tsv", write_half_then_die)
    with pytest.raises(KeyboardInterrupt):
        generate_world(out, **{**KW, "seed": 4})
    assert _files(out) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["w"]  # no temporary folder left behind
    World.load(out)


def test_make_refuses_to_replace_a_folder_that_is_not_a_world(tmp_path: Path) -> None:
    (tmp_path / "notes.txt").write_text("mine")
    with pytest.raises(OutputPathError, match="not a world"):
        generate_world(tmp_path, **KW)
    assert (tmp_path / "notes.txt").read_text() == "mine"


def test_blocked_out_fails_before_the_work(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("x")

    def never(*args: object, **kwargs: object) -> None:
        raise AssertionError("the world was generated before the output path was checked")

    monkeypatch.setattr("crossmap_ros.world.procedural.generate_world", never)
    assert main(["world", "make", "--out", str(blocker / "world")]) == 2
    assert "is a file" in capsys.readouterr().err
    assert main(["world", "geometry-features", "--connectivity", str(tmp_path), "--out", str(blocker / "g.tsv")]) == 2
    assert "is a file" in capsys.readouterr().err
