"""The real-data world links R2R and Matterport graphs in place and loads like a generated one."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from crossmap_ros.world.geometry_features import GEOMETRY_FEATURE_DIM
from crossmap_ros.world.real_world import link_real_world
from crossmap_ros.world.world import World


def test_links_in_place_and_loads(shared_data: Path, tmp_path: Path) -> None:
    out = tmp_path / "r2r"
    link_real_world(shared_data, out, progress=False)
    assert (out / "connectivity").is_symlink() and (out / "r2r").is_symlink()
    # os.walk does not descend into the symlinked folders: what it lists is what we wrote.
    own_files = sorted(str(Path(root, name).relative_to(out)) for root, _, names in os.walk(out) for name in names)
    assert own_files == ["features/geometry.tsv", "world.json"], own_files
    world = World.load(out)
    assert world.feature_dim == GEOMETRY_FEATURE_DIM
    assert len(world.split("val_unseen")) == 783
    episode = world.split("val_unseen")[0]
    assert world.features.get(episode.scan, episode.path[0]).shape == (36, GEOMETRY_FEATURE_DIM)
    link_real_world(shared_data, out, progress=False)  # a second run keeps the links and features


def test_refuses_a_folder_that_is_not_a_link(shared_data: Path, tmp_path: Path) -> None:
    (tmp_path / "connectivity").mkdir()
    with pytest.raises(FileExistsError, match="is not a link"):
        link_real_world(shared_data, tmp_path, progress=False)


def test_names_a_missing_data_folder(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match="shared data layout"):
        link_real_world(tmp_path / "nothing", tmp_path / "out", progress=False)
