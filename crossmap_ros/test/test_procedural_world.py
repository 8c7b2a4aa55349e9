"""A tiny generated world: deterministic bytes, R2R/Matterport formats, features, World.load."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from crossmap_ros.world.features import read_tsv
from crossmap_ros.world.geometry import NUM_VIEWS
from crossmap_ros.world.procedural import draw_house, generate_world
from crossmap_ros.world.procedural.instructions import ROOM_WORDS
from crossmap_ros.world.world import World

KW = dict(seed=3, houses=3, paths_per_house=12, val_seen_per_house=3, progress=False)


@pytest.fixture(scope="module")
def world_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("world")
    generate_world(root, **KW)
    return root


@pytest.fixture(scope="module")
def world(world_dir: Path) -> World:
    return World.load(world_dir)


def _files(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


def test_same_seed_same_bytes(world_dir: Path, tmp_path: Path) -> None:
    generate_world(tmp_path, **KW)
    assert _files(world_dir) == _files(tmp_path)


def test_layout_of_the_world_directory(world_dir: Path) -> None:
    meta = json.loads((world_dir / "world.json").read_text())
    assert meta["kind"] == "procedural" and meta["feature_dim"] == 128 and meta["semantic_dim"] == 62
    for split in ("train", "val_seen", "val_unseen", "test", "aug"):
        assert (world_dir / "r2r" / f"R2R_{split}.json").is_file()
    scans = (world_dir / "connectivity" / "scans.txt").read_text().split()
    assert len(scans) == 3 and all((world_dir / "houses" / f"{s}.json").is_file() for s in scans)
    entry = json.loads((world_dir / "connectivity" / f"{scans[0]}_connectivity.json").read_text())[0]
    assert set(entry) == {"image_id", "pose", "included", "visible", "unobstructed", "height"}
    assert len(entry["pose"]) == 16 and len(entry["image_id"]) == 32


def test_round_trip_and_r2r_spec(world: World) -> None:
    assert len(world.split("train")) == 12 and len(world.split("val_unseen")) == 12
    assert len(world.split("aug")) >= 10 * len(world.split("train"))
    for name in ("train", "val_seen", "val_unseen", "test", "aug"):
        for ep in world.split(name):
            g = world.graphs[ep.scan]
            assert 4 <= len(ep.path) <= 7 and 5.0 <= ep.distance <= 20.0
            assert all(g.has_edge(a, b) for a, b in zip(ep.path[:-1], ep.path[1:]))
            assert abs(g.path_length(ep.path) - ep.distance) < 0.01
            assert 0.0 <= ep.heading < 2 * np.pi
            assert len(ep.instructions) == (0 if name == "aug" else 3)
    assert not set(world.split_scans["train"]) & set(world.split_scans["val_unseen"])


def test_instructions_mention_the_goal_room(world_dir: Path, world: World) -> None:
    words = []
    for name in ("train", "val_unseen"):
        for ep in world.split(name):
            record = json.loads((world_dir / "houses" / f"{ep.scan}.json").read_text())
            vp = {v["image_id"]: v for v in record["viewpoints"]}[ep.path[-1]]
            goal = record["rooms"][vp["room"]]["type"]
            for text in ep.instructions:
                assert any(w in text.lower() for w in ROOM_WORDS[goal]), (goal, text)
                words.append(len(text.split()))
            assert len(set(ep.instructions)) == 3
    assert 20 <= np.mean(words) <= 35


def test_features_cover_every_viewpoint(world_dir: Path, world: World) -> None:
    store = read_tsv(world_dir / "features" / "panorama.tsv")
    for scan, g in world.graphs.items():
        for vp in g.nodes:
            f = store.get(scan, vp)
            assert f.shape == (NUM_VIEWS, 128) and np.isfinite(f).all()
            assert (f[:, :62] >= 0).all() and (f[:, :62] <= 1.0 + 1e-6).all()


def test_draw_house(world_dir: Path, world: World, tmp_path: Path) -> None:
    ep = world.split("train")[0]
    out = draw_house(world_dir, ep.scan, tmp_path / "house.png", ep.path)
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
