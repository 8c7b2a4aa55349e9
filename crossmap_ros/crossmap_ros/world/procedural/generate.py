"""`generate_world`: the embedded default world, written in the standard world-directory format.

Houses are split like R2R (train / val_unseen / test houses; val_seen = new paths in train
houses; aug = unlabeled paths in train houses). Every house draws from its own random streams
derived from (seed, house index), so the bytes written depend only on the arguments. The world is
written into a temporary folder beside `out_dir` and swapped in when complete, so an interrupted
run leaves the previous world whole (or none), never new features beside an old world.json.
"""

from __future__ import annotations

import dataclasses
import json
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from crossmap_ros.outputs import OutputPathError, atomic_dir
from crossmap_ros.world.features import write_tsv
from crossmap_ros.world.graph import write_connectivity
from crossmap_ros.world.procedural.catalog import CATEGORIES, ROOM_TYPES
from crossmap_ros.world.procedural.house import House, build_house
from crossmap_ros.world.procedural.instructions import InstructionWriter
from crossmap_ros.world.procedural.panorama import (
    APPEARANCE_DIM, CUES, FEATURE_DIM, SEMANTIC_DIM, PanoramaRenderer, appearance_projection, panoramas,
)
from crossmap_ros.world.procedural.paths import PathSample, sample_paths
from crossmap_ros.world.r2r import Episode, save_r2r
from crossmap_ros.world.world import feature_file_record

DEFAULT_SEED = 2024
DEFAULT_HOUSES = 90
PATHS_PER_HOUSE = 70
VAL_SEEN_PER_HOUSE = 6
AUG_FACTOR = 10
SPLITS = ("train", "val_seen", "val_unseen", "test", "aug")
FEATURES_FILE = "features/panorama.tsv"


@dataclass
class WorldSummary:
    """What was written: where, from which seed, and how much of everything."""

    root: Path
    seed: int
    scans: dict[str, list[str]]
    viewpoints: int
    edges: int
    episodes: dict[str, int]
    instructions: dict[str, int]
    feature_dim: int = FEATURE_DIM
    semantic_dim: int = SEMANTIC_DIM
    seconds: float = 0.0


def house_split(houses: int) -> dict[str, int]:
    """House counts per split: R2R's 61/11/18 of 90, at least one train house, then val_unseen."""
    if houses < 1:
        raise ValueError(f"need at least one house, got {houses}")
    test = round(houses * 0.2) if houses >= 5 else int(houses >= 3)
    val = max(int(houses >= 2), round(houses * 0.122))
    return {"train": houses - val - test, "val_unseen": val, "test": test}


def check_replaceable(out_dir: str | Path) -> Path:
    """`out_dir` may be replaced by a world: absent, empty, or a world already (never other files)."""
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise OutputPathError(f"cannot write the world to {out_dir}: it is a file")
    if out_dir.is_dir() and any(out_dir.iterdir()) and not (out_dir / "world.json").is_file():
        raise OutputPathError(f"{out_dir} holds files but is not a world (no world.json); refusing to replace it")
    return out_dir


def generate_world(
    out_dir: str | Path,
    seed: int = DEFAULT_SEED,
    houses: int = DEFAULT_HOUSES,
    paths_per_house: int = PATHS_PER_HOUSE,
    val_seen_per_house: int = VAL_SEEN_PER_HOUSE,
    aug_factor: int = AUG_FACTOR,
    progress: bool = True,
) -> WorldSummary:
    """Generate `houses` houses and their R2R splits and features into `out_dir` (atomically)."""
    final = check_replaceable(out_dir)
    with atomic_dir(final) as tmp:
        summary = _write_world(tmp, seed, houses, paths_per_house, val_seen_per_house, aug_factor, progress)
    return dataclasses.replace(summary, root=final)


def _write_world(root: Path, seed: int, houses: int, paths_per_house: int, val_seen_per_house: int,
                 aug_factor: int, progress: bool) -> WorldSummary:
    start = time.perf_counter()
    counts = house_split(houses)
    roles = ["train"] * counts["train"] + ["val_unseen"] * counts["val_unseen"] + ["test"] * counts["test"]
    projection = appearance_projection()
    splits: dict[str, list[tuple[House, PathSample, list[str]]]] = {name: [] for name in SPLITS}
    scans: dict[str, list[str]] = {"train": [], "val_seen": [], "val_unseen": [], "test": []}
    features: list[tuple[str, str, np.ndarray]] = []
    n_vps = n_edges = 0
    aug_debt = 0  # aug paths small houses could not supply, asked of the next train houses
    for index, role in enumerate(tqdm(roles, desc="houses", disable=not progress)):
        house = build_house(f"house_{index:03d}", np.random.default_rng([seed, index, 0]))
        n_vps, n_edges = n_vps + len(house.viewpoints), n_edges + len(house.edges)
        _write_house(root, house)
        renderer = PanoramaRenderer(house.layout, house.objects, house.viewpoints)
        semantic = np.stack([renderer.semantic(v) for v in house.viewpoints])
        pano = panoramas(semantic, np.random.default_rng([seed, index, 1]), projection)
        features.extend((house.scan, vp, pano[i]) for i, vp in enumerate(house.ids))
        rng = np.random.default_rng([seed, index, 2])
        writer = InstructionWriter(house)
        if role == "train":
            want_aug = aug_factor * paths_per_house + aug_debt
            groups = sample_paths(house, [paths_per_house, val_seen_per_house, want_aug], rng)
            aug_debt = want_aug - len(groups[2])
            named = {"train": groups[0], "val_seen": groups[1], "aug": groups[2]}
            scans["train"].append(house.scan)
            scans["val_seen"].append(house.scan)
        else:
            named = {role: sample_paths(house, [paths_per_house], rng)[0]}
            scans[role].append(house.scan)
        for split, samples in named.items():
            for s in samples:
                splits[split].append((house, s, [] if split == "aug" else writer.write(s, rng)))
    _write_r2r(root, splits, scans)
    rows = write_tsv(root / FEATURES_FILE, features)
    episodes = {k: len(v) for k, v in splits.items()}
    instructions = {k: sum(len(t[2]) for t in v) for k, v in splits.items()}
    meta = {
        "name": "procedural", "kind": "procedural", "seed": seed, "houses": houses,
        "feature_dim": FEATURE_DIM, "semantic_dim": SEMANTIC_DIM, "appearance_dim": APPEARANCE_DIM,
        "features": FEATURES_FILE, **feature_file_record(root / FEATURES_FILE, rows),
        "semantic_layout": {"rooms": list(ROOM_TYPES), "objects": [c.name for c in CATEGORIES], "cues": list(CUES)},
        "episodes": episodes, "instructions": instructions,
    }
    (root / "world.json").write_text(json.dumps(meta, indent=1) + "\n")
    return WorldSummary(root, seed, scans, n_vps, n_edges, episodes, instructions,
                        seconds=round(time.perf_counter() - start, 1))


def _write_house(root: Path, house: House) -> None:
    """The Matterport connectivity file and the drawing record of one house."""
    ids = house.ids
    write_connectivity(
        root / "connectivity" / f"{house.scan}_connectivity.json",
        positions={ids[v.index]: v.position for v in house.viewpoints},
        heights={ids[v.index]: 1.5 for v in house.viewpoints},
        edges=[(ids[a], ids[b]) for a, b in house.edges],
        visible=[(ids[a], ids[b]) for a, b in house.visible_pairs()],
    )
    path = root / "houses" / f"{house.scan}.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(house.record()) + "\n")


def _write_r2r(root: Path, splits: dict[str, list[tuple[House, PathSample, list[str]]]],
               scans: dict[str, list[str]]) -> None:
    """R2R_<split>.json with world-unique path ids, scans_<split>.txt and connectivity/scans.txt."""
    path_id = 0
    for split in SPLITS:
        episodes = []
        for house, s, texts in splits[split]:
            episodes.append(Episode(path_id, house.scan, [house.ids[v] for v in s.path], s.heading, s.length, texts))
            path_id += 1
        save_r2r(root / "r2r" / f"R2R_{split}.json", episodes)
    for split, names in scans.items():
        (root / "r2r" / f"scans_{split}.txt").write_text("".join(f"{n}\n" for n in names))
    all_scans = sorted({n for names in scans.values() for n in names})
    (root / "connectivity" / "scans.txt").write_text("".join(f"{n}\n" for n in all_scans))
