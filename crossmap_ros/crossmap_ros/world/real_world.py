"""A world directory over the real Matterport3D graphs and R2R instructions, without copying them.

The licence of the real data forbids shipping it, so the world directory links to it in place
(symlinks to the connectivity and R2R folders) and holds only what the project computes itself:
the connectivity-only panorama features. Training and evaluation then treat real and generated
worlds alike (`World.load`, `crossmap train --world`).
"""

from __future__ import annotations

import json
from pathlib import Path

from crossmap_ros.world.geometry_features import GEOMETRY_FEATURE_DIM, write_geometry_features

FEATURES_FILE = "features/geometry.tsv"


def link_real_world(data_dir: str | Path, out_dir: str | Path, progress: bool = True) -> Path:
    """Make `out_dir` a world over `data_dir` (the shared data layout); returns its world.json."""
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
    features = out_dir / FEATURES_FILE
    if not features.is_file():
        features.parent.mkdir(parents=True, exist_ok=True)
        partial = features.with_suffix(".partial")
        write_geometry_features(links["connectivity"], partial, progress=progress)
        partial.rename(features)
    meta = {
        "name": "r2r-geometry",
        "kind": "matterport",
        "feature_dim": GEOMETRY_FEATURE_DIM,
        "features": FEATURES_FILE,
        "source": str(data_dir),
        "note": "connectivity and r2r link to the real data in place; only the features are ours",
    }
    meta_path = out_dir / "world.json"
    meta_path.write_text(json.dumps(meta, indent=1) + "\n")
    return meta_path
