"""A world directory over the real Matterport3D graphs and R2R instructions, without copying them.

The licence of the real data forbids shipping it, so the world directory links to it in place
(symlinks to the connectivity and R2R folders) and holds only what the project computes itself:
the connectivity-only panorama features, or, with `features`, a memory-mapped copy of a
researcher's own feature file (R2R ResNet TSV or HAMT/DUET HDF5, world/feature_import.py).
Training and evaluation then treat real and generated worlds alike (`World.load`,
`crossmap train --world`). world.json is written last, so a world is whole once it exists.
"""

from __future__ import annotations

import json
from pathlib import Path

from crossmap_ros.outputs import write_text_atomic
from crossmap_ros.world.feature_import import import_features
from crossmap_ros.world.geometry_features import GEOMETRY_FEATURE_DIM, write_geometry_features
from crossmap_ros.world.graph import load_scans
from crossmap_ros.world.world import feature_file_record

FEATURES_FILE = "features/geometry.tsv"
IMPORTED_FEATURES_FILE = "features/panorama.npy"


def link_real_world(data_dir: str | Path, out_dir: str | Path, progress: bool = True,
                    features: str | Path | None = None, features_dtype: str = "float16") -> Path:
    """Make `out_dir` a world over `data_dir` (the shared data layout); returns its world.json.

    `features`: a feature file to use instead of the geometry features, converted once into
    `features/panorama.npy` (stored as `features_dtype`)."""
    data_dir = Path(data_dir).resolve()
    out_dir = Path(out_dir)
    links = {
        "connectivity": data_dir / "matterport" / "connectivity",
        "r2r": data_dir / "r2r",
    }
    for target in links.values():
        if not target.is_dir():
            raise FileNotFoundError(f"{data_dir}: expected the folder {target} (shared data layout)")
    out_dir.mkdir(parents=True, exist_ok=True)
    for name, target in links.items():
        link = out_dir / name
        if link.is_symlink() and link.resolve() == target:
            continue
        if link.exists() or link.is_symlink():
            raise FileExistsError(f"{link} exists and is not a link to {target}; remove it first")
        link.symlink_to(target, target_is_directory=True)
    meta = {"kind": "matterport", "source": str(data_dir)}
    if features is None:
        meta.update(_geometry_features(links["connectivity"], out_dir, progress))
    else:
        target = out_dir / IMPORTED_FEATURES_FILE
        summary = import_features(features, load_scans(links["connectivity"]), target, features_dtype)
        meta.update({
            "name": "r2r-features", "feature_dim": summary.feature_dim, "features": IMPORTED_FEATURES_FILE,
            **feature_file_record(target, summary.rows), "features_dtype": summary.dtype,
            "features_source": str(Path(features).resolve()), "features_source_rows_skipped": summary.skipped,
            "note": "connectivity and r2r link to the real data in place; features converted from features_source",
        })
    meta_path = out_dir / "world.json"
    write_text_atomic(meta_path, json.dumps(meta, indent=1) + "\n")
    return meta_path


def _geometry_features(connectivity: Path, out_dir: Path, progress: bool) -> dict[str, object]:
    """Compute the connectivity-only features once (kept when already complete); their world.json entries."""
    features = out_dir / FEATURES_FILE
    record: dict[str, int] = {}
    if not features.is_file():  # only ever renamed into place complete
        features.parent.mkdir(parents=True, exist_ok=True)
        partial = features.with_suffix(".partial")
        rows = write_geometry_features(connectivity, partial, progress=progress)
        partial.rename(features)
        record = feature_file_record(features, rows)
    record.setdefault("feature_bytes", features.stat().st_size)
    return {
        "name": "r2r-geometry", "feature_dim": GEOMETRY_FEATURE_DIM, "features": FEATURES_FILE, **record,
        "note": "connectivity and r2r link to the real data in place; only the features are ours",
    }
