"""Which held-out words cost the navigator its SR: room names, verbs or stop phrases (issue 11).

  crossmap bench robustness_breakdown [--checkpoint DIR] [--world DIR] [--split val_unseen] [--json]

The `synonyms` robustness copy (world/robustness.py) replaces room names, verbs and stop phrases
at once. Here each kind is replaced alone, with the same HELD_OUT vocabulary and seed, and every
copy is scored by the reference metrics as `crossmap eval` scores a split (eval/rollouts/scoring.py).
Default checkpoint: the shipped navigator; default world: artifacts/world.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import torch

from crossmap_ros.model.shipped import default_checkpoint
from crossmap_ros.eval.rollouts.scoring import NavigatorScorer
from crossmap_ros.world.procedural.instructions import ROOM_WORDS
from crossmap_ros.world.robustness import rewritten_episodes
from crossmap_ros.world.spoken import HELD_OUT
from crossmap_ros.world.world import World

STOP_PHRASES = frozenset({"stop", "wait", "halt", "come to a stop"})
PARTS = {
    "rooms": frozenset(name for names in ROOM_WORDS.values() for name in names),
    "stop phrases": STOP_PHRASES,
    "verbs": frozenset(HELD_OUT.words) - STOP_PHRASES,
}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--checkpoint", type=Path, help="navigator checkpoint (default: the shipped one)")
    parser.add_argument("--world", type=Path, default=Path("artifacts/world"))
    parser.add_argument("--split", default="val_unseen")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    torch.set_num_threads(1)
    checkpoint = args.checkpoint or default_checkpoint()
    world = World.load(args.world)
    episodes = world.split(args.split)
    scorer = NavigatorScorer(world, checkpoint)
    copies = {"original": episodes,
              **{f"{part} only": rewritten_episodes(episodes, "synonyms", only=only) for part, only in PARTS.items()},
              "all (the synonyms copy)": rewritten_episodes(episodes, "synonyms")}
    rows = {}
    for name, eps in copies.items():
        changed = sum(a != b for ep, orig in zip(eps, episodes) for a, b in zip(ep.instructions, orig.instructions))
        rows[name] = {"changed": changed, **scorer.score(eps)}
    if args.json:
        print(json.dumps({"checkpoint": str(checkpoint), "world": str(args.world), "split": args.split,
                          "rows": rows}, indent=1))
        return 0
    base = rows["original"]["SR"]
    total = sum(len(ep.instructions) for ep in episodes)
    print(f"checkpoint {checkpoint}, world {args.world}, split {args.split} ({total} instructions)")
    print("| copy | instructions changed | SR | SPL | SR drop |")
    print("|---|---|---|---|---|")
    for name, r in rows.items():
        print(f"| {name} | {r['changed']} | {r['SR']:.3f} | {r['SPL']:.3f} | {base - r['SR']:+.3f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
