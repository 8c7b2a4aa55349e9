"""Bring-your-own features (issue 13, item 3): `world link-r2r --features` on synthetic files
written exactly as the releases lay them out, R2R's ResNet TSV and HAMT/DUET's HDF5."""

from __future__ import annotations

import base64
import csv
import json
import mmap
from pathlib import Path

import h5py
import numpy as np
import pytest

from crossmap_ros.cli import main
from crossmap_ros.train.env import WorldTables
from crossmap_ros.world.feature_import import graph_keys, import_features
from crossmap_ros.world.features import FeatureFormatError
from crossmap_ros.world.graph import load_scans, write_connectivity
from crossmap_ros.world.r2r import Episode, save_r2r
from crossmap_ros.world.real_world import link_real_world
from crossmap_ros.world.world import World

# Ids as in Matterport (scan ids, 32-hex viewpoints), plus one with an underscore: an HDF5 key
# `<scan>_<viewpoint>` must be looked up, never split.
SCANS = {"17DRP5sb8fy": ["0e92a69a50414253a23043758f111cec", "1e3f4a1b2c3d4e5f6a7b8c9d0e1f2a3b", "vp_3"],
         "2azQ1b91cZZ": ["5b9b2794954e4694a45fc424a8643081", "8c7d6e5f4a3b2c1d0e9f8a7b6c5d4e3f"]}
RESNET_DIM = 2048


def _data_dir(root: Path) -> Path:
    """A tiny copy of the shared data layout: matterport/connectivity and r2r."""
    conn = root / "matterport" / "connectivity"
    for scan, vps in SCANS.items():
        positions = {vp: (2.0 * i, 0.0, 1.5) for i, vp in enumerate(vps)}
        write_connectivity(conn / f"{scan}_connectivity.json", positions, dict.fromkeys(vps, 1.5),
                           list(zip(vps, vps[1:])))
    (conn / "scans.txt").write_text("".join(f"{s}\n" for s in SCANS))
    save_r2r(root / "r2r" / "R2R_train.json",
             [Episode(1, "17DRP5sb8fy", SCANS["17DRP5sb8fy"][:2], 0.0, 2.0, ["walk ahead"])])
    return root


def _features(dim: int, seed: int = 0) -> dict[tuple[str, str], np.ndarray]:
    rng = np.random.default_rng(seed)
    return {(s, vp): rng.uniform(0, 4, size=(36, dim)).astype(np.float32) for s, vps in SCANS.items() for vp in vps}


def _write_r2r_tsv(path: Path, feats: dict[tuple[str, str], np.ndarray]) -> None:
    """As R2R's precompute_img_features.py writes ResNet-152-imagenet.tsv."""
    fieldnames = ["scanId", "viewpointId", "image_w", "image_h", "vfov", "features"]
    with path.open("w", newline="") as handle:
        writer = csv.DictWriter(handle, delimiter="\t", fieldnames=fieldnames)
        for (scan, vp), arr in feats.items():
            writer.writerow({"scanId": scan, "viewpointId": vp, "image_w": 640, "image_h": 480, "vfov": 60,
                             "features": base64.b64encode(arr.astype(np.float32).tobytes()).decode("ascii")})


def _write_hamt_hdf5(path: Path, feats: dict[tuple[str, str], np.ndarray], dtype: type = np.float32) -> None:
    """As HAMT/DUET read it: `f['%s_%s' % (scan, viewpoint)][...]` is (36, D)."""
    with h5py.File(path, "w") as handle:
        for (scan, vp), arr in feats.items():
            handle.create_dataset(f"{scan}_{vp}", data=arr.astype(dtype))


def test_resnet_tsv_becomes_a_float16_memory_map(tmp_path: Path) -> None:
    data = _data_dir(tmp_path / "data")
    feats = _features(RESNET_DIM)
    extra = {("otherScan", "ffff"): np.zeros((36, RESNET_DIM), np.float32)}  # not in the graphs: skipped
    source = tmp_path / "ResNet-152-imagenet.tsv"
    _write_r2r_tsv(source, {**extra, **feats})
    meta_path = link_real_world(data, tmp_path / "world", progress=False, features=source)
    meta = json.loads(meta_path.read_text())
    assert (meta["feature_dim"], meta["features"], meta["features_dtype"]) == (RESNET_DIM, "features/panorama.npy", "float16")
    assert meta["feature_rows"] == 5 and meta["features_source_rows_skipped"] == 1
    stored = np.load(tmp_path / "world" / "features" / "panorama.npy", mmap_mode="r")
    assert isinstance(stored, np.memmap) and stored.dtype == np.float16 and stored.shape == (5, 36, RESNET_DIM)
    world = World.load(tmp_path / "world")
    for (scan, vp), arr in feats.items():
        got = world.features.get(scan, vp)
        assert got.dtype == np.float32 and not got.flags.writeable
        np.testing.assert_allclose(got, arr, rtol=1e-3, atol=1e-3)  # float16 rounding only
    assert len(world.split("train")) == 1


def test_training_tables_keep_the_memory_map(tmp_path: Path) -> None:
    """The env's tables index the store's float16 memory map (no float32 copy of the file) and
    gather float32 rows per batch: a 3 GB ResNet-152 set costs its batches, not its size."""
    data = _data_dir(tmp_path / "data")
    feats = _features(RESNET_DIM)
    source = tmp_path / "ResNet-152-imagenet.tsv"
    _write_r2r_tsv(source, feats)
    link_real_world(data, tmp_path / "world", progress=False, features=source)
    world = World.load(tmp_path / "world")
    tables = WorldTables.build(world)
    assert tables.features.dtype == np.float16 and np.shares_memory(tables.features, world.features.array)
    base = tables.features
    while base is not None and not isinstance(base, mmap.mmap):  # the view's chain ends at the file's mapping
        base = base.base
    assert isinstance(base, mmap.mmap)
    nodes = np.arange(len(tables.keys))[::-1].copy()
    views = tables.panoramas(nodes)
    assert views.dtype == np.float32 and views.shape == (len(nodes), 36, RESNET_DIM)
    for node, panorama in zip(nodes, views):
        np.testing.assert_array_equal(panorama, world.features.get(*tables.keys[node]))
    obs = tables.observe(nodes, np.zeros(len(nodes), np.float32))
    np.testing.assert_array_equal(obs.views, views)
    slot = np.flatnonzero(tables.cand_mask[nodes[0]])[0]
    np.testing.assert_array_equal(obs.cand_feats[0, slot], views[0, tables.cand_view[nodes[0], slot]])


def test_hamt_hdf5_per_viewpoint_datasets(tmp_path: Path) -> None:
    data = _data_dir(tmp_path / "data")
    feats = _features(768, seed=1)
    source = tmp_path / "pth_vit_base_patch16_224_imagenet.hdf5"
    _write_hamt_hdf5(source, feats)
    assert main(["world", "link-r2r", "--data", str(data), "--out", str(tmp_path / "world"),
                 "--features", str(source), "--features-dtype", "float32"]) == 0
    world = World.load(tmp_path / "world")
    assert world.feature_dim == 768
    for (scan, vp), arr in feats.items():
        np.testing.assert_array_equal(world.features.get(scan, vp), arr)


def test_incomplete_or_wrong_files_are_named(tmp_path: Path) -> None:
    graphs = load_scans(_data_dir(tmp_path / "data") / "matterport" / "connectivity")
    feats = _features(16)
    missing = tmp_path / "missing.hdf5"
    _write_hamt_hdf5(missing, {k: v for k, v in feats.items() if k[1] != "vp_3"})
    out = tmp_path / "out" / "panorama.npy"
    with pytest.raises(FeatureFormatError, match=r"missing\.hdf5: no features for 1 of 5 viewpoints .*vp_3"):
        import_features(missing, graphs, out)
    assert not out.exists() and list(out.parent.iterdir()) == []  # nothing half-written left
    big = tmp_path / "big.hdf5"
    _write_hamt_hdf5(big, {k: v * 1e5 for k, v in feats.items()})
    with pytest.raises(FeatureFormatError, match="beyond the float16 range"):
        import_features(big, graphs, out)
    assert import_features(big, graphs, out, dtype="float32").rows == 5
    wrong = tmp_path / "wrong.hdf5"
    _write_hamt_hdf5(wrong, {k: v[:12] for k, v in feats.items()})
    with pytest.raises(FeatureFormatError, match=r"wrong\.hdf5: scan .* must have shape \(36, D\), got \(12, 16\)"):
        import_features(wrong, graphs, out)


def test_rows_follow_the_graph_order(tmp_path: Path) -> None:
    graphs = load_scans(_data_dir(tmp_path / "data") / "matterport" / "connectivity")
    feats = _features(4)
    source = tmp_path / "f.tsv"
    _write_r2r_tsv(source, dict(reversed(list(feats.items()))))
    import_features(source, graphs, tmp_path / "p.npy", dtype="float32")
    stored = np.load(tmp_path / "p.npy")
    keys = graph_keys(graphs)
    assert (tmp_path / "p.keys.tsv").read_text().splitlines() == [f"{s}\t{v}" for s, v in keys]
    np.testing.assert_array_equal(stored, np.stack([feats[k] for k in keys]))
