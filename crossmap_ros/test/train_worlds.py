"""A tiny hand-made world for the training tests: grid houses written with the world/ writers.

Each scan is a 3x3 grid of viewpoints 2 m apart; panorama features are random per viewpoint;
instructions name the moves ("north east ..."), so a policy can learn them from language.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from crossmap_ros.world.features import write_tsv
from crossmap_ros.world.graph import write_connectivity
from crossmap_ros.world.r2r import Episode, save_r2r

FEATURE_DIM = 8
SIDE = 3
_MOVES = {(0, 1): "north", (0, -1): "south", (1, 0): "east", (-1, 0): "west"}


def _vp(scan: str, x: int, y: int) -> str:
    return f"{scan}_{x}{y}"


def _episodes(scan: str, rng: np.random.Generator, first_id: int, count: int) -> list[Episode]:
    """Random self-avoiding walks of 2-4 edges; the instruction names each move."""
    out: list[Episode] = []
    while len(out) < count:
        x, y = (int(v) for v in rng.integers(0, SIDE, size=2))
        cells, words = [(x, y)], []
        for _ in range(int(rng.integers(2, 5))):
            options = [(dx, dy) for dx, dy in _MOVES if 0 <= x + dx < SIDE and 0 <= y + dy < SIDE
                       and (x + dx, y + dy) not in cells]
            if not options:
                break
            dx, dy = options[int(rng.integers(len(options)))]
            x, y = x + dx, y + dy
            cells.append((x, y))
            words.append(_MOVES[(dx, dy)])
        if len(cells) < 3:
            continue
        path = [_vp(scan, cx, cy) for cx, cy in cells]
        text = "walk " + " then ".join(words) + " and stop"
        out.append(Episode(first_id + len(out), scan, path, float(rng.uniform(0, 2 * np.pi)),
                           2.0 * (len(path) - 1), [text, text.replace("walk", "go")]))
    return out


def make_grid_world(root: Path, seed: int = 0, per_split: int = 12) -> Path:
    """Write a 4-scan grid world (train: 2 scans, val_seen: train scans, val_unseen: 2 others)."""
    rng = np.random.default_rng(seed)
    scans = ["g0", "g1", "g2", "g3"]
    features = {}
    for scan in scans:
        positions = {_vp(scan, x, y): (2.0 * x, 2.0 * y, 1.5) for x in range(SIDE) for y in range(SIDE)}
        edges = [(_vp(scan, x, y), _vp(scan, x + dx, y + dy)) for x in range(SIDE) for y in range(SIDE)
                 for dx, dy in ((1, 0), (0, 1)) if x + dx < SIDE and y + dy < SIDE]
        write_connectivity(root / "connectivity" / f"{scan}_connectivity.json", positions,
                           {vp: 1.5 for vp in positions}, edges)
        for vp in positions:
            features[(scan, vp)] = rng.normal(size=(36, FEATURE_DIM)).astype(np.float32)
    (root / "connectivity" / "scans.txt").write_text("\n".join(scans) + "\n")
    splits = {"train": ["g0", "g1"], "val_seen": ["g0", "g1"], "val_unseen": ["g2", "g3"]}
    next_id = 0
    for split, split_scans in splits.items():
        episodes = []
        for scan in split_scans:
            episodes += _episodes(scan, rng, next_id, per_split)
            next_id += per_split
        save_r2r(root / "r2r" / f"R2R_{split}.json", episodes)
        (root / "r2r" / f"scans_{split}.txt").write_text("\n".join(split_scans) + "\n")
    write_tsv(root / "features" / "panorama.tsv", features)
    meta = {"name": "grid", "kind": "procedural", "seed": seed, "feature_dim": FEATURE_DIM,
            "semantic_dim": 0, "features": "features/panorama.tsv"}
    (root / "world.json").write_text(json.dumps(meta))
    return root


def tiny_cmt_on_grid(root: Path, max_steps: int):
    """(NavEnv, train InstructionDataset, tiny CMT in eval mode: no dropout) on a fresh grid world."""
    import torch

    from crossmap_ros.model.language import InstructionTokenizer
    from crossmap_ros.train.config import TrainConfig, build_model, model_config
    from crossmap_ros.train.data import InstructionDataset
    from crossmap_ros.train.env import NavEnv, WorldTables
    from crossmap_ros.world.world import World

    world = World.load(make_grid_world(root))
    tables = WorldTables.build(world)
    data = InstructionDataset.build(world.split("train"), InstructionTokenizer(), "none")
    config = TrainConfig(model_size="tiny", max_steps=max_steps)
    torch.manual_seed(0)
    model = build_model("cmt", model_config("cmt", config, tables.feature_dim)).eval()
    return NavEnv(tables, config.max_steps), data, model


def add_unlabeled_paths(root: Path) -> Path:
    """R2R_aug.json beside the world's files: its train paths without instructions (DBT's
    augmentation paths for the speaker to label)."""
    from crossmap_ros.world.r2r import load_r2r, save_r2r

    train = load_r2r(root / "r2r" / "R2R_train.json")
    for ep in train:
        ep.path_id, ep.instructions = f"a{ep.path_id}", []
    save_r2r(root / "r2r" / "R2R_aug.json", train)
    return root
