"""How well navigators fit their training instructions, and how much of it carries to new paths.

  crossmap bench fit_gap RUN_OR_CHECKPOINT [...] [--world DIR] [--episodes 134] [--seed 0] [--json]

Each navigator is scored (greedy, the reference metrics, as `crossmap eval --checkpoint`) on the
same fixed random sample of episodes of train, val_seen and val_unseen (all instructions of each
sampled episode). A low train SR is underfitting; a train SR far above val_seen (the training
houses, other paths) is fitting the training instructions and paths themselves, not the houses.
A run folder means its best/ checkpoint. The sample SR's binomial std is printed beside it.
"""

from __future__ import annotations

import argparse
import json
import math
import random
from pathlib import Path

import torch

from crossmap_ros.eval.rollouts.scoring import NavigatorScorer
from crossmap_ros.world.world import World

SPLITS = ("train", "val_seen", "val_unseen")


def checkpoint_of(source: Path) -> Path:
    """A run folder's best/ checkpoint, or the checkpoint folder itself."""
    return source / "best" if (source / "best" / "config.json").is_file() else source


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("sources", nargs="+", type=Path, help="run folders or checkpoint folders")
    parser.add_argument("--world", type=Path, default=Path("artifacts/world"))
    parser.add_argument("--episodes", type=int, default=134, help="episodes sampled per split")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    torch.set_num_threads(1)
    world = World.load(args.world)
    samples = {}
    for split in SPLITS:
        episodes = list(world.split(split))
        random.Random(args.seed).shuffle(episodes)
        samples[split] = episodes[:args.episodes]
    rows = {}
    for source in args.sources:
        scorer = NavigatorScorer(world, checkpoint_of(source))
        rows[str(source)] = {split: scorer.score(eps) for split, eps in samples.items()}
    counts = {split: sum(len(e.instructions) for e in eps) for split, eps in samples.items()}
    if args.json:
        print(json.dumps({"world": str(args.world), "seed": args.seed, "instructions": counts, "rows": rows}, indent=1))
        return 0
    print(f"world {args.world}, {args.episodes} episodes per split (seed {args.seed}): "
          + ", ".join(f"{split} {n} instructions" for split, n in counts.items()))
    print("| navigator | train SR | val_seen SR | val_unseen SR | train - val_seen | train - val_unseen |")
    print("|---|---|---|---|---|---|")
    for name, by_split in rows.items():
        sr = {split: by_split[split]["SR"] for split in SPLITS}
        cells = [f"{sr[s]:.3f} ± {math.sqrt(sr[s] * (1 - sr[s]) / counts[s]):.3f}" for s in SPLITS]
        cells += [f"{sr['train'] - sr['val_seen']:+.3f}", f"{sr['train'] - sr['val_unseen']:+.3f}"]
        print(f"| {name} | " + " | ".join(cells) + " |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
