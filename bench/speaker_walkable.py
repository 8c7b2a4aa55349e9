"""Speakers side by side on one split (not a test): the model card's speaker measures (text
metrics, rooms on path, identical outputs), followability by one navigator, and the walkable
measures of eval/walkable.py (first move, complete), for each speaker checkpoint given.

    .venv/bin/python bench/speaker_walkable.py --world artifacts/world \
        --navigator crossmap_ros/crossmap_ros/weights/embedded/cmt \
        --speakers artifacts/runs/speaker_w42/speaker artifacts/runs/speaker_w80/speaker [--split val_unseen]

The measures are the model card's (train/model_card.speaker_report). Every path of the split, one
description each (beam 3, the describer's n-gram blocking and length penalty), from the episode's
start heading; the navigator also supplies o_a to a cmt_o_a speaker.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import torch

from crossmap_ros.model.describe import PathDescriber
from crossmap_ros.model.hardware import cpu_model_and_flags
from crossmap_ros.train.model_card import speaker_report
from crossmap_ros.eval.rollouts.scoring import NavigatorScorer
from crossmap_ros.world.procedural.rooms import node_room_types
from crossmap_ros.world.world import World


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--world", type=Path, required=True)
    parser.add_argument("--navigator", type=Path, required=True)
    parser.add_argument("--speakers", type=Path, nargs="+", required=True)
    parser.add_argument("--split", default="val_unseen")
    parser.add_argument("--beam", type=int, default=3)
    args = parser.parse_args()
    torch.set_num_threads(1)
    world = World.load(args.world)
    episodes = world.split(args.split)
    scorer = NavigatorScorer(world, args.navigator)
    rooms = node_room_types(args.world)
    print(f"# {args.split} of {args.world} ({len(episodes)} paths), beam {args.beam}, navigator {args.navigator}; "
          f"CPU {cpu_model_and_flags()[0]}, one thread")
    for speaker in args.speakers:
        describer = PathDescriber.from_checkpoints(args.navigator, speaker)
        texts = describer.describe_episodes(world, episodes, args.beam)
        report = speaker_report(world, episodes, texts, rooms, scorer)
        row = {"speaker": str(speaker), "window": describer.speaker.config.max_tokens, **report["text"],
               "rooms_on_path": report["rooms"].get("rooms_on_path"),
               "identical": report["identical"]["identical_fraction"],
               "followability_SR": report["followability"]["SR"], **report["walkable"], "example": texts[0]}
        print(json.dumps(row), flush=True)


if __name__ == "__main__":
    main()
