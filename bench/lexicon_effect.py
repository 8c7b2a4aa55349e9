"""The lexicon's effect (not a test): a navigator's SR on a split and every rewritten copy, read
three ways: as heard, through its lexicon.json alone (model/lexicon.py: misheard words), and
through the lexicon with general knowledge (model/knowledge.py: WordNet).

    .venv/bin/python bench/lexicon_effect.py --world artifacts/world \
        --checkpoint crossmap_ros/crossmap_ros/weights/embedded/cmt [--split val_unseen] [--vocabulary held_out]

Same rollouts as the model card's (eval/rollouts/scoring.NavigatorScorer, greedy, full split); the copies
are world/robustness.rewritten_episodes (seed 0), so with the held-out vocabulary the numbers match
`crossmap world robustness`. `--split val_seen --vocabulary augment` is the development measure:
the training-side vocabulary on the seen split, never the held-out words or val_unseen.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import torch

from crossmap_ros.model.hardware import cpu_model_and_flags
from crossmap_ros.model.lexicon import load_lexicon
from crossmap_ros.eval.rollouts.scoring import NavigatorScorer
from crossmap_ros.world.robustness import rewritten_episodes
from crossmap_ros.world.spoken import AUGMENT, HELD_OUT, REWRITES
from crossmap_ros.world.world import World

VOCABULARIES = {"held_out": HELD_OUT, "augment": AUGMENT}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--world", type=Path, required=True)
    parser.add_argument("--checkpoint", type=Path, required=True)
    parser.add_argument("--split", default="val_unseen")
    parser.add_argument("--vocabulary", choices=sorted(VOCABULARIES), default="held_out")
    parser.add_argument("--rewrites", nargs="*", choices=REWRITES, default=list(REWRITES),
                        help="rewritten copies to score (none: the original split only, e.g. real R2R)")
    args = parser.parse_args()
    torch.set_num_threads(1)
    world = World.load(args.world)
    episodes = world.split(args.split)
    scorer = NavigatorScorer(world, args.checkpoint)
    knowing = scorer.lexicon  # as the checkpoint loads: with general knowledge where WordNet is installed
    plain = load_lexicon(args.checkpoint, general_knowledge=False)
    if plain is None:
        raise SystemExit(f"{args.checkpoint} has no lexicon.json: nothing to compare")
    readings = {"as heard": None, "lexicon": plain, "lexicon + knowledge": knowing}
    print(f"# {args.checkpoint} on {args.world} {args.split}, {args.vocabulary} vocabulary; "
          f"{len(plain.words)} lexicon words, {len(plain.phrases)} bigrams; {knowing.knowledge_note}; "
          f"CPU {cpu_model_and_flags()[0]}")
    vocabulary = VOCABULARIES[args.vocabulary]
    rows = {}
    for name in ["original", *args.rewrites]:
        copy = episodes if name == "original" else rewritten_episodes(episodes, name, vocabulary)
        rows[name] = {}
        for label, lexicon in readings.items():
            scorer.lexicon = lexicon
            rows[name][label] = scorer.score(copy)["SR"]
        print(json.dumps({name: rows[name]}), flush=True)
    labels = list(readings)
    print("| copy | " + " | ".join(f"SR {label}" for label in labels) + " | SR drop, lexicon + knowledge |")
    print("|---" * (len(labels) + 2) + "|")
    base = rows["original"][labels[-1]]
    for name, row in rows.items():
        print(f"| {name} | " + " | ".join(f"{row[label]:.3f}" for label in labels) + f" | {base - row[labels[-1]]:.3f} |")


if __name__ == "__main__":
    main()
