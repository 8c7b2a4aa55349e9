"""A World: graphs, panorama features and R2R splits, from a world directory or from parts.

World directory (the embedded procedural world and real data share it):
  world.json                         {"name", "kind", "seed", "feature_dim", "semantic_dim",
                                      "features": "features/panorama.tsv", ...}
  connectivity/<scan>_connectivity.json, connectivity/scans.txt
  r2r/R2R_<split>.json, r2r/scans_<split>.txt
  features/panorama.tsv (or .h5/.hdf5, or .npy + .keys.tsv)
A world is refused at load when it is partial (an interrupted write, a cut copy): every viewpoint
of the graphs must have features, and when world.json records `feature_rows` / `feature_bytes`
the feature file must have exactly those, so a file cut at a row boundary is caught too.
"""

from __future__ import annotations

import json
import re
import statistics
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from crossmap_ros.world.features import FeatureFormatError, FeatureStore, load_features
from crossmap_ros.world.graph import NavGraph, load_scans, read_scan_list
from crossmap_ros.world.r2r import Episode, load_r2r


class IncompleteWorldError(FeatureFormatError):
    """A world whose feature file is partial; the message names the file and what is missing."""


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

    def scan_of(self, path: Sequence[str]) -> str:
        """The one scan whose graph holds every node of `path` (node ids are unique per scan only).

        ValueError naming the path when it is empty, when no scan holds all of it (an unknown
        node id, or nodes of different scans) or when several do (then the caller must say which).
        """
        if not path:
            raise ValueError("an empty path is in no scan")
        scans = [scan for scan, graph in self.graphs.items() if all(node in graph for node in path)]
        if len(scans) == 1:
            return scans[0]
        if scans:
            raise ValueError(f"path {list(path)} is in several scans {scans}: say which")
        unknown = [node for node in path if not any(node in graph for graph in self.graphs.values())]
        if unknown:
            more = f" and {len(unknown) - 1} more" if len(unknown) > 1 else ""
            reason = f"unknown node id {unknown[0]!r}{more}"
        else:
            reason = "its nodes are in different scans"
        raise ValueError(f"no scan holds every node of path {list(path)}: {reason}")

    @property
    def feature_dim(self) -> int | None:
        """F of the panorama features, or None when the world has none loaded."""
        return None if self.features is None else self.features.feature_dim

    @classmethod
    def load(cls, root: str | Path, with_features: bool = True) -> World:
        """Load a world directory (see the module docstring); validates R2R against the graphs.

        `with_features=False` skips reading the panorama file (statistics, evaluation).
        """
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
        if meta.get("features"):
            _check_recorded_size(root / meta["features"], meta, meta_path)
        features_file = root / meta["features"] if with_features and meta.get("features") else None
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
        if features is not None:
            rows = (meta or {}).get("feature_rows")
            if rows is not None and rows != len(features):
                raise IncompleteWorldError(
                    f"{features.source}: {len(features)} feature rows but world.json records {rows} "
                    "(a partial or cut file; remake the world)"
                )
            check_feature_coverage(features, graphs)
        info = dict(meta or {"name": Path(connectivity_dir).parent.name, "kind": "matterport"})
        if features is not None:
            info.setdefault("feature_dim", features.feature_dim)
            info.setdefault("features", str(features_file))
        return cls(graphs, features, episodes, info, scan_lists)


def check_feature_coverage(features: FeatureStore, graphs: dict[str, NavGraph]) -> None:
    """Every viewpoint of every graph has features, else IncompleteWorldError naming the file and the gap."""
    missing = [(scan, vp) for scan, graph in graphs.items() for vp in graph.nodes if (scan, vp) not in features]
    if missing:
        total = sum(len(g) for g in graphs.values())
        scan, vp = missing[0]
        raise IncompleteWorldError(
            f"{features.source}: no features for {len(missing)} of {total} viewpoints "
            f"(first: scan {scan} viewpoint {vp}); the file is partial or belongs to other graphs"
        )


def _check_recorded_size(path: Path, meta: dict[str, Any], meta_path: Path) -> None:
    """The feature file exists and has the byte size world.json records (cheap: no read)."""
    if not path.is_file():
        raise IncompleteWorldError(f"{meta_path}: its feature file {path} is missing")
    expected = meta.get("feature_bytes")
    if expected is not None and path.stat().st_size != expected:
        raise IncompleteWorldError(
            f"{path}: {path.stat().st_size} bytes but {meta_path} records {expected} "
            "(a partial or cut file; remake the world)"
        )


def feature_file_record(path: Path, rows: int) -> dict[str, int]:
    """The `feature_rows` and `feature_bytes` entries of world.json for a finished feature file."""
    return {"feature_rows": rows, "feature_bytes": path.stat().st_size}


def _split_names(r2r_dir: Path) -> list[str]:
    """Split names from R2R_<split>.json files, in sorted order."""
    if not r2r_dir.is_dir():
        raise FileNotFoundError(f"R2R directory not found: {r2r_dir}")
    return sorted(p.stem[len("R2R_"):] for p in r2r_dir.glob("R2R_*.json"))


WORD = re.compile(r"[a-z]+(?:'[a-z]+)?")
"""A word of an instruction for statistics: lower-cased letters with an optional apostrophe part."""


def _summary(values: list[float]) -> dict[str, float]:
    if not values:
        return {"mean": 0.0, "min": 0.0, "max": 0.0}
    return {"mean": round(statistics.fmean(values), 3), "min": round(min(values), 3), "max": round(max(values), 3)}


def world_statistics(world: World) -> dict[str, Any]:
    """Sizes of houses, graphs, paths and language, to compare a world with R2R."""
    graphs = world.graphs.values()
    lengths = [float(w) for g in graphs for _, _, w in g.graph.edges(data="weight")]
    degrees = [float(d) for g in graphs for _, d in g.graph.degree()]
    stats: dict[str, Any] = {
        "name": world.meta.get("name"),
        "kind": world.meta.get("kind"),
        "houses": len(world.graphs),
        "viewpoints": sum(len(g) for g in graphs),
        "viewpoints_per_house": _summary([float(len(g)) for g in graphs]),
        "edges": len(lengths),
        "edge_length_m": _summary(lengths),
        "degree": _summary(degrees),
        "feature_dim": world.feature_dim if world.features is not None else world.meta.get("feature_dim"),
        "splits": {},
    }
    vocabulary: set[str] = set()
    for name, episodes in world.splits.items():
        words = [WORD.findall(text.lower()) for ep in episodes for text in ep.instructions]
        split_vocab = {w for ws in words for w in ws}
        vocabulary |= split_vocab
        stats["splits"][name] = {
            "episodes": len(episodes),
            "houses": len({ep.scan for ep in episodes}),
            "instructions": len(words),
            "path_length_m": _summary([ep.distance for ep in episodes]),
            "path_edges": _summary([float(len(ep.path) - 1) for ep in episodes]),
            "words_per_instruction": _summary([float(len(ws)) for ws in words]),
            "vocabulary": len(split_vocab),
        }
    stats["vocabulary"] = len(vocabulary)
    return stats
