"""Panorama feature files: the R2R TSV format and an HDF5 equivalent, behind one `FeatureStore`.

TSV (exactly as R2R's `csv.DictReader(f, delimiter='\\t', fieldnames=TSV_FIELDNAMES)` reads it):
tab-delimited, no header, one row per viewpoint with fields scanId, viewpointId, image_w, image_h,
vfov, features; `features` is base64 of the float32 array (36, F) in C order. F is not stored: it
is the decoded byte length / (36 * 4), and every row of a file must agree.

HDF5 (our layout, chosen so that a file opens with one read, not one per viewpoint):
  /features    float32 (N, 36, F)
  /scans       utf-8 strings (N,)
  /viewpoints  utf-8 strings (N,)
  attrs: num_views = 36, feature_dim = F, image_w, image_h, vfov.
(The HAMT/DUET layout, one dataset per `<scan>_<viewpoint>`, is converted by world/feature_import.py.)

NPY (large feature sets, memory-mapped rather than read: ResNet-152 features of R2R are 3 GB as
float32): `<name>.npy` float16 or float32 (N, 36, F) and `<name>.keys.tsv`, one
`scan<TAB>viewpoint` line per row in row order. Rows are converted to float32 one at a time.
"""

from __future__ import annotations

import base64
import csv
import sys
from collections.abc import Iterable, Iterator, Mapping
from pathlib import Path
from typing import Union

import numpy as np

from crossmap_ros.world.geometry import NUM_VIEWS

TSV_FIELDNAMES = ["scanId", "viewpointId", "image_w", "image_h", "vfov", "features"]
Key = tuple[str, str]
FeatureSource = Union[Mapping[Key, np.ndarray], Iterable[tuple[str, str, np.ndarray]], "FeatureStore"]


class FeatureFormatError(ValueError):
    """A feature file or array is malformed; the message names the file, key and problem."""


class MissingFeatureError(KeyError):
    """No features for a (scan, viewpoint); the message names the key and the file."""

    def __str__(self) -> str:
        return str(self.args[0])


def _raise_field_size_limit() -> None:
    """Allow the very long base64 field (R2R rows are ~400 kB); sys.maxsize overflows on some C longs."""
    limit = sys.maxsize
    while True:
        try:
            csv.field_size_limit(limit)
            return
        except OverflowError:
            limit //= 2


STORED_DTYPES = (np.float16, np.float32)
"""Dtypes a store keeps as they are (float16 halves a large file; `get` always returns float32)."""
_CHECK_ROWS = 256
"""Viewpoints per block of the NaN/inf check, so a memory-mapped file is never read whole."""


class FeatureStore:
    """(N, 36, F) panorama features indexed by (scan, viewpoint), in memory or memory-mapped."""

    def __init__(self, keys: list[Key], array: np.ndarray, source: str = "<memory>") -> None:
        self.source = source
        array = np.asarray(array)
        if array.dtype not in STORED_DTYPES:
            array = array.astype(np.float32)
        array = np.ascontiguousarray(array)
        if array.ndim != 3 or array.shape[1] != NUM_VIEWS or array.shape[0] != len(keys):
            raise FeatureFormatError(
                f"{source}: features must have shape ({len(keys)}, {NUM_VIEWS}, F), got {array.shape}"
            )
        self._index: dict[Key, int] = {}
        for row, key in enumerate(keys):
            if key in self._index:
                raise FeatureFormatError(f"{source}: duplicate features for scan {key[0]} viewpoint {key[1]}")
            self._index[key] = row
        _check_finite(array, keys, source)
        array.setflags(write=False)
        self._array = array
        self._keys = list(keys)

    @classmethod
    def from_items(cls, items: FeatureSource, source: str = "<memory>") -> FeatureStore:
        """Build a store from a mapping {(scan, vp): (36, F)} or an iterable of (scan, vp, array)."""
        keys: list[Key] = []
        arrays: list[np.ndarray] = []
        for scan, vp, feats in _iter_items(items):
            keys.append((scan, vp))
            arrays.append(_check_panorama(feats, scan, vp, source))
        if not arrays:
            raise FeatureFormatError(f"{source}: no features")
        dims = {a.shape[1] for a in arrays}
        if len(dims) > 1:
            raise FeatureFormatError(f"{source}: rows disagree on the feature dimension: {sorted(dims)}")
        return cls(keys, np.stack(arrays), source)

    @property
    def feature_dim(self) -> int:
        """F, the length of one view's feature vector."""
        return int(self._array.shape[2])

    @property
    def array(self) -> np.ndarray:
        """The read-only (N, 36, F) rows in file order and stored dtype (float16 or float32), still
        memory-mapped when the store is: index it with `rows_of`, convert what you gather."""
        return self._array

    def rows_of(self, keys: Iterable[Key]) -> np.ndarray:
        """(K,) int64 row of each (scan, viewpoint) in `array`; MissingFeatureError names the first
        key the store lacks."""
        return np.asarray([self._row_of(scan, vp) for scan, vp in keys], dtype=np.int64)

    def get(self, scan: str, vp: str) -> np.ndarray:
        """(36, F) float32 read-only features of viewpoint `vp` in `scan`."""
        return self._row(self._row_of(scan, vp))

    def _row_of(self, scan: str, vp: str) -> int:
        row = self._index.get((scan, vp))
        if row is None:
            raise MissingFeatureError(f"{self.source}: no features for scan {scan} viewpoint {vp}")
        return row

    def _row(self, row: int) -> np.ndarray:
        if self._array.dtype == np.float32:
            return self._array[row]
        out = self._array[row].astype(np.float32)
        out.setflags(write=False)
        return out

    def keys(self) -> list[Key]:
        """All (scan, viewpoint) keys in file order."""
        return list(self._keys)

    def items(self) -> Iterator[tuple[Key, np.ndarray]]:
        """((scan, vp), (36, F)) pairs in file order."""
        for row, key in enumerate(self._keys):
            yield key, self._row(row)

    def __contains__(self, key: object) -> bool:
        return key in self._index

    def __len__(self) -> int:
        return len(self._keys)

    def __repr__(self) -> str:
        return f"FeatureStore({len(self)} viewpoints, feature_dim={self.feature_dim}, source={self.source!r})"


def _iter_items(items: FeatureSource) -> Iterator[tuple[str, str, np.ndarray]]:
    """Yield (scan, vp, array) from a mapping/FeatureStore or an iterable of triples."""
    if hasattr(items, "items"):
        for (scan, vp), feats in items.items():  # type: ignore[union-attr]
            yield scan, vp, feats
    else:
        yield from items  # type: ignore[misc]


def _check_panorama(feats: np.ndarray, scan: str, vp: str, source: str) -> np.ndarray:
    """A (36, F) finite float32 copy of `feats`, or an error naming the key."""
    arr = np.asarray(feats, dtype=np.float32)
    if arr.ndim != 2 or arr.shape[0] != NUM_VIEWS or arr.shape[1] == 0:
        raise FeatureFormatError(
            f"{source}: scan {scan} viewpoint {vp}: features must have shape ({NUM_VIEWS}, F), got {arr.shape}"
        )
    if not np.isfinite(arr).all():
        raise FeatureFormatError(f"{source}: scan {scan} viewpoint {vp}: features contain NaN or inf")
    return arr


def _check_finite(array: np.ndarray, keys: list[Key], source: str) -> None:
    """Reject NaN/inf, naming the first offending viewpoint; block by block (memory maps)."""
    bad = np.concatenate([
        ~np.isfinite(array[start:start + _CHECK_ROWS]).all(axis=(1, 2))
        for start in range(0, len(array), _CHECK_ROWS)
    ] or [np.zeros(0, dtype=bool)])
    if bad.any():
        scan, vp = keys[int(np.argmax(bad))]
        raise FeatureFormatError(
            f"{source}: scan {scan} viewpoint {vp}: features contain NaN or inf ({int(bad.sum())} viewpoints affected)"
        )


def write_tsv(
    path: str | Path,
    features: FeatureSource,
    image_w: int = 640,
    image_h: int = 480,
    vfov: int = 60,
) -> int:
    """Write features in the R2R TSV format; streams rows, returns the number written."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    count = 0
    dim: int | None = None
    with path.open("w", newline="") as handle:
        writer = csv.DictWriter(handle, delimiter="\t", fieldnames=TSV_FIELDNAMES)
        for scan, vp, feats in _iter_items(features):
            arr = _check_panorama(feats, scan, vp, str(path))
            if dim is not None and arr.shape[1] != dim:
                raise FeatureFormatError(
                    f"{path}: scan {scan} viewpoint {vp}: feature dimension {arr.shape[1]} differs from earlier rows ({dim})"
                )
            dim = arr.shape[1]
            writer.writerow(
                {
                    "scanId": scan,
                    "viewpointId": vp,
                    "image_w": image_w,
                    "image_h": image_h,
                    "vfov": vfov,
                    "features": base64.b64encode(arr.tobytes()).decode("ascii"),
                }
            )
            count += 1
    return count


def iter_tsv(path: str | Path) -> Iterator[tuple[str, str, np.ndarray]]:
    """Stream (scan, vp, (36, F) float32) rows of an R2R feature TSV, one row in memory at a time."""
    path = _require_file(path)
    _raise_field_size_limit()
    dim: int | None = None
    with path.open(newline="") as handle:
        reader = csv.DictReader(handle, delimiter="\t", fieldnames=TSV_FIELDNAMES)
        for line, item in enumerate(reader, start=1):
            arr = _decode_row(item, path, line)
            if dim is not None and arr.shape[1] != dim:
                raise FeatureFormatError(
                    f"{path}:{line}: scan {item['scanId']} viewpoint {item['viewpointId']}: "
                    f"feature dimension {arr.shape[1]} differs from earlier rows ({dim})"
                )
            dim = arr.shape[1]
            yield item["scanId"], item["viewpointId"], arr  # type: ignore[misc]
    if dim is None:
        raise FeatureFormatError(f"{path}: no feature rows")


def read_tsv(path: str | Path) -> FeatureStore:
    """Read an R2R feature TSV into a FeatureStore (F inferred, checked equal on every row)."""
    keys: list[Key] = []
    rows: list[np.ndarray] = []
    for scan, vp, arr in iter_tsv(path):
        keys.append((scan, vp))
        rows.append(arr)
    return FeatureStore(keys, np.stack(rows), str(path))


def _require_file(path: str | Path) -> Path:
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"feature file not found: {path}")
    return path


def _decode_row(item: dict[str, str | None], path: Path, line: int) -> np.ndarray:
    """Decode one TSV row's features into (36, F), with errors naming file, line and key."""
    where = f"{path}:{line}: scan {item.get('scanId')} viewpoint {item.get('viewpointId')}"
    encoded = item.get("features")
    if not encoded or None in item:
        raise FeatureFormatError(f"{where}: expected {len(TSV_FIELDNAMES)} tab-separated fields {TSV_FIELDNAMES}")
    try:
        raw = base64.b64decode(encoded, validate=True)
    except ValueError as error:
        raise FeatureFormatError(f"{where}: features field is not valid base64 ({error})") from None
    if len(raw) == 0 or len(raw) % (NUM_VIEWS * 4):
        raise FeatureFormatError(
            f"{where}: {len(raw)} feature bytes is not a whole (36, F) float32 array"
        )
    return np.frombuffer(raw, dtype=np.float32).reshape(NUM_VIEWS, -1)


def write_hdf5(path: str | Path, features: FeatureSource, image_w: int = 640, image_h: int = 480, vfov: int = 60) -> int:
    """Write features in the HDF5 layout of this module's docstring; returns the row count."""
    import h5py

    store = features if isinstance(features, FeatureStore) else FeatureStore.from_items(features, str(path))
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    strings = h5py.string_dtype("utf-8")
    keys = store.keys()
    with h5py.File(path, "w") as handle:
        handle.create_dataset("features", data=np.stack([store.get(*k) for k in keys]))
        handle.create_dataset("scans", data=[k[0] for k in keys], dtype=strings)
        handle.create_dataset("viewpoints", data=[k[1] for k in keys], dtype=strings)
        handle.attrs.update(
            num_views=NUM_VIEWS, feature_dim=store.feature_dim, image_w=image_w, image_h=image_h, vfov=vfov
        )
    return len(keys)


def read_hdf5(path: str | Path) -> FeatureStore:
    """Read the HDF5 layout of this module's docstring into a FeatureStore."""
    import h5py

    path = _require_file(path)
    with h5py.File(path, "r") as handle:
        for name in ("features", "scans", "viewpoints"):
            if name not in handle:
                raise FeatureFormatError(
                    f"{path}: missing dataset /{name} (a file with one dataset per <scan>_<viewpoint>, as "
                    "HAMT and DUET release, is imported by `crossmap world link-r2r --features`)"
                )
        array = handle["features"][()]
        scans = [s.decode() if isinstance(s, bytes) else str(s) for s in handle["scans"][()]]
        vps = [s.decode() if isinstance(s, bytes) else str(s) for s in handle["viewpoints"][()]]
    if array.dtype != np.float32:
        raise FeatureFormatError(f"{path}: /features must be float32, got {array.dtype}")
    if len(scans) != len(vps):
        raise FeatureFormatError(f"{path}: /scans has {len(scans)} entries but /viewpoints {len(vps)}")
    return FeatureStore(list(zip(scans, vps)), array, str(path))


def npy_keys_path(path: str | Path) -> Path:
    """The key index beside an NPY feature file: `<name>.keys.tsv`."""
    path = Path(path)
    return path.with_name(path.stem + ".keys.tsv")


def write_npy_keys(path: str | Path, keys: list[Key]) -> None:
    """Write the key index of an NPY feature file (one `scan<TAB>viewpoint` line per row)."""
    Path(path).write_text("".join(f"{scan}\t{vp}\n" for scan, vp in keys))


def read_npy(path: str | Path) -> FeatureStore:
    """Memory-map an NPY feature file and its key index (see the module docstring)."""
    path = _require_file(path)
    index = _require_file(npy_keys_path(path))
    try:
        array = np.load(path, mmap_mode="r", allow_pickle=False)
    except ValueError as error:
        raise FeatureFormatError(f"{path}: not a readable .npy array (truncated?): {error}") from None
    keys: list[Key] = []
    for line, text in enumerate(index.read_text().splitlines(), start=1):
        fields = text.split("\t")
        if len(fields) != 2 or not all(fields):
            raise FeatureFormatError(f"{index}:{line}: expected 'scan<TAB>viewpoint', got {text!r}")
        keys.append((fields[0], fields[1]))
    if array.dtype not in STORED_DTYPES:
        raise FeatureFormatError(f"{path}: dtype must be float16 or float32, got {array.dtype}")
    if array.ndim != 3 or array.shape[0] != len(keys):
        raise FeatureFormatError(f"{path}: {array.shape[0] if array.ndim else 0} rows but {index} lists {len(keys)} keys")
    return FeatureStore(keys, array, str(path))


def load_features(path: str | Path) -> FeatureStore:
    """Read a feature file, choosing the format by suffix (.tsv, .h5/.hdf5 or .npy)."""
    suffix = Path(path).suffix.lower()
    if suffix == ".tsv":
        return read_tsv(path)
    if suffix in (".h5", ".hdf5"):
        return read_hdf5(path)
    if suffix == ".npy":
        return read_npy(path)
    raise FeatureFormatError(f"{path}: unknown feature file type {suffix!r} (expected .tsv, .h5, .hdf5 or .npy)")
