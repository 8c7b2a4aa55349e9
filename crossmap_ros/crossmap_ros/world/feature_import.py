"""Bring-your-own panorama features: convert a released feature file into a world's NPY store.

Accepted sources, read in exactly the layouts their releases use:
- the R2R TSV (ResNet-152-imagenet.tsv: scanId, viewpointId, image_w, image_h, vfov, features =
  base64 of float32 (36, 2048)), streamed row by row;
- HDF5 as the HAMT and DUET code releases write it: one dataset per key `<scan>_<viewpoint>`,
  shape (36, D), looked up by the graph's viewpoints (ids may contain underscores, so keys are
  never split);
- our own HDF5 layout (world/features.py), read in blocks.
The output (world/features.py, NPY) is written one viewpoint at a time with plain writes, so a
3 GB file is never held in memory, and stored as float16 by default (half the size; ResNet and ViT
features lie far inside its range, and a value outside it is refused rather than turned to inf).
Rows are put in the graph's order; every viewpoint of the graphs must have features.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from crossmap_ros.outputs import atomic_file
from crossmap_ros.world.features import (
    FeatureFormatError,
    Key,
    iter_tsv,
    npy_keys_path,
    write_npy_keys,
)
from crossmap_ros.world.geometry import NUM_VIEWS
from crossmap_ros.world.graph import NavGraph

DTYPES = {"float16": np.float16, "float32": np.float32}


@dataclass(frozen=True)
class ImportSummary:
    """What a conversion wrote: rows (= graph viewpoints), F, dtype, and source rows it skipped."""

    rows: int
    feature_dim: int
    dtype: str
    skipped: int


def graph_keys(graphs: Mapping[str, NavGraph]) -> list[Key]:
    """Every (scan, viewpoint) of the graphs, sorted: the row order of an imported store."""
    return [(scan, vp) for scan in sorted(graphs) for vp in sorted(graphs[scan].nodes)]


def import_features(source: str | Path, graphs: Mapping[str, NavGraph], out: str | Path,
                    dtype: str = "float16") -> ImportSummary:
    """Convert `source` (R2R TSV or HDF5) into `out` (.npy + .keys.tsv) for the viewpoints of `graphs`."""
    source, out = Path(source), Path(out)
    if dtype not in DTYPES:
        raise ValueError(f"unknown feature dtype {dtype!r}; choose from {sorted(DTYPES)}")
    if not source.is_file():
        raise FileNotFoundError(f"feature file not found: {source}")
    keys = graph_keys(graphs)
    suffix = source.suffix.lower()
    if suffix == ".tsv":
        items = (((scan, vp), arr) for scan, vp, arr in iter_tsv(source))
    elif suffix in (".h5", ".hdf5"):
        items = _hdf5_items(source, keys)
    else:
        raise FeatureFormatError(f"{source}: unknown feature file type {suffix!r} (expected .tsv, .h5 or .hdf5)")
    return _write_store(items, keys, out, dtype, source)


def _hdf5_items(path: Path, keys: list[Key]) -> Iterator[tuple[Key, np.ndarray]]:
    """Per-key (HAMT/DUET) or our layout, one viewpoint read at a time."""
    import h5py

    with h5py.File(path, "r") as handle:
        if {"features", "scans", "viewpoints"} <= set(handle):
            index = {
                (_text(s), _text(v)): i
                for i, (s, v) in enumerate(zip(handle["scans"][()], handle["viewpoints"][()]))
            }
            for key in keys:
                if key in index:
                    yield key, handle["features"][index[key]]
            return
        for scan, vp in keys:
            name = f"{scan}_{vp}"
            if name in handle:
                dataset = handle[name]
                if not isinstance(dataset, h5py.Dataset):
                    raise FeatureFormatError(f"{path}: /{name} is a group, expected a ({NUM_VIEWS}, D) dataset")
                yield (scan, vp), dataset[()]


def _text(value: bytes | str) -> str:
    return value.decode() if isinstance(value, bytes) else str(value)


class _NpyRows:
    """A (rows, 36, D) .npy file filled row by row at each row's offset with plain writes, so the
    data goes through the page cache and never counts as the process's memory (a memmap would)."""

    def __init__(self, path: Path, rows: int, dim: int, dtype: type[np.floating]) -> None:
        layout = np.lib.format.open_memmap(path, mode="w+", dtype=dtype, shape=(rows, NUM_VIEWS, dim))
        self.offset, self.row_bytes, self.dim, self.dtype = layout.offset, layout[0].nbytes, dim, dtype
        del layout  # only its header and size were needed
        self.handle = path.open("r+b")

    def write(self, row: int, values: np.ndarray) -> None:
        self.handle.seek(self.offset + row * self.row_bytes)
        self.handle.write(np.ascontiguousarray(values, dtype=self.dtype).tobytes())


def _write_store(items: Iterator[tuple[Key, np.ndarray]], keys: list[Key], out: Path,
                 dtype: str, source: Path) -> ImportSummary:
    """Write the (len(keys), 36, D) store row by row; renamed into place only when complete.

    Source rows of viewpoints the graphs do not have are skipped (and counted)."""
    row_of = {key: i for i, key in enumerate(keys)}
    filled = np.zeros(len(keys), dtype=bool)
    skipped = 0
    with atomic_file(out) as tmp, contextlib.ExitStack() as closing:
        store: _NpyRows | None = None
        for (scan, vp), feats in items:
            if (scan, vp) not in row_of:
                skipped += 1
                continue
            arr = np.asarray(feats)
            where = f"{source}: scan {scan} viewpoint {vp}"
            if arr.ndim != 2 or arr.shape[0] != NUM_VIEWS or arr.shape[1] == 0:
                raise FeatureFormatError(f"{where}: features must have shape ({NUM_VIEWS}, D), got {arr.shape}")
            if store is None:
                store = _NpyRows(tmp, len(keys), arr.shape[1], DTYPES[dtype])
                closing.callback(store.handle.close)
            if arr.shape[1] != store.dim:
                raise FeatureFormatError(f"{where}: feature dimension {arr.shape[1]} differs from earlier rows ({store.dim})")
            row = row_of[(scan, vp)]
            if filled[row]:
                raise FeatureFormatError(f"{where}: duplicate features")
            with np.errstate(over="ignore"):
                stored = arr.astype(DTYPES[dtype])
            if not np.isfinite(stored).all():
                reason = "NaN or inf" if not np.isfinite(arr).all() else f"values beyond the {dtype} range"
                raise FeatureFormatError(f"{where}: features contain {reason}")
            store.write(row, stored)
            filled[row] = True
        if store is None:
            raise FeatureFormatError(f"{source}: no features for any viewpoint of the graphs")
        if not filled.all():
            missing = [keys[i] for i in np.flatnonzero(~filled)]
            raise FeatureFormatError(
                f"{source}: no features for {len(missing)} of {len(keys)} viewpoints of the graphs "
                f"(first: scan {missing[0][0]} viewpoint {missing[0][1]})"
            )
        closing.close()
        with atomic_file(npy_keys_path(out)) as keys_tmp:
            write_npy_keys(keys_tmp, keys)
    return ImportSummary(len(keys), store.dim, dtype, skipped)
