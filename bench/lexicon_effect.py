"""The lexicon's effect (not a test): a navigator's SR on val_unseen and every rewritten copy, with
its lexicon.json (model/lexicon.py: misheard words read as training words) and without it.

    .venv/bin/python bench/lexicon_effect.py --world artifacts/world \
        --checkpoint crossmap_ros/crossmap_ros/models/embedded/cmt [--split val_unseen]

Same rollouts as the model card's (train/scoring.NavigatorScorer, greedy, full split); the copies
are world/robustness.rewritten_episodes (seed 0), so the numbers match `crossmap world robustness`.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import torch

from crossmap_ros.model.hardware import cpu_model_and_flags
from crossmap_ros.train.scoring import NavigatorScorer
from crossmap_ros.world.robustness import rewritten_episodes
from crossmap_ros.world.spoken import REWRITES
from crossmap_ros.world.world import World


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--world", type=Path, required=True)
    parser.add_argument("--checkpoint", type=Path, required=True)
    parser.add_argument("--split", default="val_unseen")
    args = parser.parse_args()
    torch.set_num_threads(1)
    world = World.load(args.world)
    episodes = world.split(args.split)
    scorer = NavigatorScorer(world, args.checkpoint)
    lexicon = scorer.lexicon
    if lexicon is None:
        raise SystemExit(f"{args.checkpoint} has no lexicon.json: nothing to compare")
    print(f"# {args.checkpoint} on {args.world} {args.split}; {len(lexicon.words)} lexicon words; "
          f"CPU {cpu_model_and_flags()[0]}")
    rows = {}
    for name, copy in [("original", episodes), *((k, rewritten_episodes(episodes, k)) for k in REWRITES)]:
        rows[name] = {}
        for label, used in (("without", None), ("with", lexicon)):
            scorer.lexicon = used
            rows[name][label] = scorer.score(copy)["SR"]
        print(json.dumps({name: rows[name]}), flush=True)
    base = rows["original"]["with"]
    print("| copy | SR without lexicon | SR with lexicon | SR drop with lexicon |\n|---|---|---|---|")
    for name, row in rows.items():
        print(f"| {name} | {row['without']:.3f} | {row['with']:.3f} | {base - row['with']:.3f} |")


if __name__ == "__main__":
    main()
