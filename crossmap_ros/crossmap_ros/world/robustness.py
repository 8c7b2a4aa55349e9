"""The robustness evaluation: rewritten copies of a split, as extra R2R splits of a linked world.

  crossmap world robustness --world artifacts/world --out artifacts/robustness [--checkpoint C]

writes OUT/ as a world whose entries link to the original's (nothing large is copied) and whose
r2r/ adds R2R_<split>_<rewrite>.json for each rewrite of world/spoken.py (asr, polite, synonyms,
spoken = all three) with the HELD_OUT vocabulary, which training augmentation never uses. Same
path ids, paths and headings; only the words change. Each is scored like any split:
  crossmap eval --checkpoint C --world OUT --split val_unseen_synonyms --out FILE
With --checkpoint the command also scores the original split and every copy
(eval/rollouts/robustness.py) and prints the SR drops.
"""

from __future__ import annotations

from collections.abc import Container
from pathlib import Path

import numpy as np

from crossmap_ros.world.r2r import Episode, load_r2r, save_r2r
from crossmap_ros.world.spoken import HELD_OUT, REWRITES, Vocabulary, rewrite


def linked_world(world: Path, out: Path) -> Path:
    """A world folder whose entries link to `world`'s, with its own r2r/ for extra splits."""
    out = Path(out)
    (out / "r2r").mkdir(parents=True, exist_ok=True)
    for entry in Path(world).iterdir():
        target = out / entry.name
        if entry.name != "r2r" and not target.exists():
            target.symlink_to(entry.resolve())
    for entry in (Path(world) / "r2r").iterdir():
        target = out / "r2r" / entry.name
        if not target.exists():
            target.symlink_to(entry.resolve())
    return out


def rewritten_episodes(episodes: list[Episode], kind: str, vocabulary: Vocabulary = HELD_OUT,
                       seed: int = 0, only: Container[str] | None = None) -> list[Episode]:
    """Copies of `episodes` whose every instruction went through rewrite `kind` (deterministic);
    `only` limits the synonym swaps to those template phrases (bench/robustness_breakdown.py)."""
    rng = np.random.default_rng([seed, REWRITES.index(kind)])
    return [ep.with_instructions([rewrite(kind, text, vocabulary, rng, only) for text in ep.instructions])
            for ep in episodes]


def write_robustness_world(world: Path, out: Path, split: str = "val_unseen", seed: int = 0) -> dict[str, Path]:
    """Link `world` into `out` and add one rewritten copy of `split` per rewrite; {split name: file}."""
    linked = linked_world(world, out)
    episodes = load_r2r(Path(world) / "r2r" / f"R2R_{split}.json")
    scans = (Path(world) / "r2r" / f"scans_{split}.txt").read_text()
    written = {}
    for kind in REWRITES:
        name = f"{split}_{kind}"
        path = linked / "r2r" / f"R2R_{name}.json"
        path.unlink(missing_ok=True)  # a link left by an earlier run over a world that had it
        save_r2r(path, rewritten_episodes(episodes, kind, seed=seed))
        (linked / "r2r" / f"scans_{name}.txt").unlink(missing_ok=True)
        (linked / "r2r" / f"scans_{name}.txt").write_text(scans)
        written[name] = path
    return written
