"""A World: graphs, panorama features and R2R splits, from a world directory or from parts.

World directory (the embedded procedural world and real data share it):
  world.json                         {"name", "kind", "seed", "feature_dim", "semantic_dim",
                                      "features": "features/panorama.tsv", ...}
  connectivity/<scan>_connectivity.json, connectivity/scans.txt
  r2r/R2R_<split>.json, r2r/scans_<split>.txt
  features/panorama.tsv (or .h5/.hdf5)
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from crossmap_ros.world.features import FeatureFormatError, FeatureStore, load_features
from crossmap_ros.world.graph import NavGraph, load_scans, read_scan_list
from crossmap_ros.world.r2r import Episode, load_r2r


@dataclass
class World:
    """Everything an agent, trainer or evaluator needs about one set of houses."""

    graphs: dict[str, NavGraph]
    features: FeatureStore | None
    splits: dict[str, list[Episode]]
    meta: dict[str, Any] = field(default_factory=dict)
    split_scans: dict[str, list[str]] = field(default_factory=dict)
    """Scan ids per split from r2r/scans_<split>.txt (splits without episodes, e.g. test, too)."""

    def split(self, name: str) -> list[Episode]:
        """Episodes of split `name` (KeyError listing the splits there are)."""
        if name not in self.splits:
            raise KeyError(f"world {self.meta.get('name', '?')}: no split {name!r} (have {sorted(self.splits)})")
        return self.splits[name]

    @property
    def feature_dim(self) -> int | None:
        """F of the panorama features, or None when the world has none loaded."""
        return None if self.features is None else self.features.feature_dim

    @classmethod
    def load(cls, root: str | Path) -> World:
        """Load a world directory (see the module docstring); validates R2R against the graphs."""
        root = Path(root)
        meta_path = root / "world.json"
        if not meta_path.is_file():
            raise FileNotFoundError(f"not a world directory (no world.json): {root}")
        try:
            meta = json.loads(meta_path.read_text())
        except json.JSONDecodeError as error:
            raise ValueError(f"{meta_path}: not valid JSON ({error})") from None
        if not isinstance(meta, dict):
            raise ValueError(f"{meta_path}: expected a JSON object")
        features_file = root / meta["features"] if meta.get("features") else None
        world = cls.from_parts(root / "connectivity", root / "r2r", features_file, meta=meta)
        expected = meta.get("feature_dim")
        if world.features is not None and expected is not None and expected != world.feature_dim:
            raise FeatureFormatError(
                f"{meta_path}: feature_dim {expected} but {world.features.source} has {world.feature_dim}"
            )
        return world

    @classmethod
    def from_parts(
        cls,
        connectivity_dir: str | Path,
        r2r_dir: str | Path,
        features_file: str | Path | None = None,
        splits: list[str] | None = None,
        meta: dict[str, Any] | None = None,
    ) -> World:
        """Assemble a world from data kept where it is (e.g. ../shared/data), nothing copied.

        `splits` default to every r2r/R2R_<split>.json found; `features_file` may be None for
        uses that need no panoramas (statistics, evaluation).
        """
        r2r_dir = Path(r2r_dir)
        graphs = load_scans(connectivity_dir)
        names = splits if splits is not None else _split_names(r2r_dir)
        episodes = {name: load_r2r(r2r_dir / f"R2R_{name}.json", graphs) for name in names}
        scan_lists = {
            p.stem[len("scans_"):]: read_scan_list(p) for p in sorted(r2r_dir.glob("scans_*.txt"))
        }
        features = load_features(features_file) if features_file is not None else None
        info = dict(meta or {"name": Path(connectivity_dir).parent.name, "kind": "matterport"})
        if features is not None:
            info.setdefault("feature_dim", features.feature_dim)
            info.setdefault("features", str(features_file))
        return cls(graphs, features, episodes, info, scan_lists)


def _split_names(r2r_dir: Path) -> list[str]:
    """Split names from R2R_<split>.json files, in sorted order."""
    if not r2r_dir.is_dir():
        raise FileNotFoundError(f"R2R directory not found: {r2r_dir}")
    return sorted(p.stem[len("R2R_"):] for p in r2r_dir.glob("R2R_*.json"))
