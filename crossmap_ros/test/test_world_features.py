"""Feature files: R2R TSV byte-compatible with R2R's reader, HDF5 round trip, clear errors."""

from __future__ import annotations

import base64
import csv
from pathlib import Path

import numpy as np
import pytest

from crossmap_ros.world.features import (
    TSV_FIELDNAMES,
    FeatureFormatError,
    FeatureStore,
    MissingFeatureError,
    load_features,
    read_hdf5,
    read_tsv,
    write_hdf5,
    write_tsv,
)


def _features(dim: int = 7) -> dict[tuple[str, str], np.ndarray]:
    rng = np.random.default_rng(0)
    return {("scanA", f"vp{i}"): rng.normal(size=(36, dim)).astype(np.float32) for i in range(3)}


def test_tsv_round_trip_and_r2r_reader(tmp_path: Path) -> None:
    feats = _features()
    path = tmp_path / "f.tsv"
    assert write_tsv(path, feats) == 3
    store = read_tsv(path)
    assert store.feature_dim == 7 and len(store) == 3
    for (scan, vp), arr in feats.items():
        np.testing.assert_array_equal(store.get(scan, vp), arr)
    # The way R2R's code reads the file.
    with path.open() as handle:
        rows = list(csv.DictReader(handle, delimiter="\t", fieldnames=TSV_FIELDNAMES))
    assert [r["viewpointId"] for r in rows] == ["vp0", "vp1", "vp2"]
    assert (rows[0]["image_w"], rows[0]["image_h"], rows[0]["vfov"]) == ("640", "480", "60")
    decoded = np.frombuffer(base64.b64decode(rows[1]["features"]), dtype=np.float32).reshape(36, 7)
    np.testing.assert_array_equal(decoded, feats[("scanA", "vp1")])


def test_tsv_streams_triples_and_wide_rows(tmp_path: Path) -> None:
    big = np.ones((36, 2048), dtype=np.float32)
    path = tmp_path / "big.tsv"
    write_tsv(path, iter([("s", "v", big)]))
    assert load_features(path).get("s", "v").shape == (36, 2048)


def test_hdf5_round_trip(tmp_path: Path) -> None:
    feats = _features(5)
    path = tmp_path / "f.h5"
    write_hdf5(path, feats)
    store = read_hdf5(path)
    assert store.keys() == list(feats)
    np.testing.assert_array_equal(load_features(path).get("scanA", "vp2"), feats[("scanA", "vp2")])


def test_missing_key_names_key_and_file(tmp_path: Path) -> None:
    path = tmp_path / "f.tsv"
    write_tsv(path, _features())
    with pytest.raises(MissingFeatureError, match=r"f\.tsv: no features for scan scanA viewpoint nope"):
        read_tsv(path).get("scanA", "nope")


def test_wrong_shape_and_nan_rejected(tmp_path: Path) -> None:
    with pytest.raises(FeatureFormatError, match=r"viewpoint v: .*shape \(36, F\), got \(35, 4\)"):
        write_tsv(tmp_path / "x.tsv", [("s", "v", np.zeros((35, 4)))])
    bad = np.zeros((36, 4), dtype=np.float32)
    bad[3, 1] = np.nan
    with pytest.raises(FeatureFormatError, match="viewpoint v: features contain NaN"):
        FeatureStore.from_items([("s", "v", bad)])
    with pytest.raises(FeatureFormatError, match="dimension 5 differs"):
        write_tsv(tmp_path / "y.tsv", [("s", "a", np.zeros((36, 4))), ("s", "b", np.zeros((36, 5)))])


def test_malformed_tsv_rows(tmp_path: Path) -> None:
    path = tmp_path / "bad.tsv"
    odd = base64.b64encode(np.zeros(37, dtype=np.float32).tobytes()).decode()
    path.write_text(f"s\tv\t640\t480\t60\t{odd}\n")
    with pytest.raises(FeatureFormatError, match=r"bad\.tsv:1: scan s viewpoint v: 148 feature bytes"):
        read_tsv(path)
    path.write_text("s\tv\t640\n")
    with pytest.raises(FeatureFormatError, match="expected 6 tab-separated fields"):
        read_tsv(path)
    nan = base64.b64encode(np.full((36, 2), np.nan, dtype=np.float32).tobytes()).decode()
    path.write_text(f"s\tv\t640\t480\t60\t{nan}\n")
    with pytest.raises(FeatureFormatError, match=r"bad\.tsv: scan s viewpoint v: features contain NaN"):
        read_tsv(path)


def test_duplicate_and_unknown_suffix(tmp_path: Path) -> None:
    arr = np.zeros((36, 2), dtype=np.float32)
    with pytest.raises(FeatureFormatError, match="duplicate features for scan s viewpoint v"):
        FeatureStore.from_items([("s", "v", arr), ("s", "v", arr)])
    with pytest.raises(FeatureFormatError, match="unknown feature file type"):
        load_features(tmp_path / "f.bin")
    with pytest.raises(FileNotFoundError, match="missing.tsv"):
        read_tsv(tmp_path / "missing.tsv")
