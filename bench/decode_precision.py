"""fp32 against bf16 autocast for the speaker's beam decodes, side by side (not a test).

    .venv/bin/python bench/decode_precision.py --world artifacts/world [--paths 128] [--reps 3]

The DBT loop decodes its synthetic instructions under the run's precision (train/dbt/run.py
`_decode`); this measures what that buys with the shipped CMT and speaker
(model/shipped.py): seconds a path at the shipped beam and n-gram blocking, in
batches of 64 (the loop's DECODE_BATCH), the two precisions alternating so machine noise hits
both, the share of paths whose text is the same in both, and each one's text scores against
the split's human instructions (eval/text_metrics.py). Prints the CPU and its deciding flags.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import torch

from crossmap_ros.eval.text_metrics import text_scores
from crossmap_ros.model.decoding import BEAM_SIZE
from crossmap_ros.model.describe import PathDescriber
from crossmap_ros.model.hardware import machine_summary
from crossmap_ros.model.shipped import default_checkpoint, default_speaker
from crossmap_ros.world.world import World


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--world", type=Path, required=True)
    parser.add_argument("--split", default="val_unseen")
    parser.add_argument("--paths", type=int, default=128)
    parser.add_argument("--reps", type=int, default=3)
    parser.add_argument("--beam", type=int, default=BEAM_SIZE)
    args = parser.parse_args()
    torch.set_num_threads(1)
    world = World.load(args.world)
    describer = PathDescriber.from_checkpoints(default_checkpoint(), default_speaker())
    episodes = world.split(args.split)[: args.paths]
    seconds: dict[str, list[float]] = {"fp32": [], "bf16": []}
    texts: dict[str, list[str]] = {}
    for _ in range(args.reps):
        for precision in seconds:
            tic = time.perf_counter()
            with torch.inference_mode(), torch.autocast("cpu", dtype=torch.bfloat16, enabled=precision == "bf16"):
                texts[precision] = describer.describe_episodes(world, episodes, args.beam, batch=64)
            seconds[precision].append((time.perf_counter() - tic) / len(episodes))
    best = {p: min(s) for p, s in seconds.items()}
    same = sum(a == b for a, b in zip(texts["fp32"], texts["bf16"])) / len(episodes)
    references = {str(ep.path_id): list(ep.instructions) for ep in episodes}
    quality = {p: {k: round(v, 4) for k, v in text_scores(dict(zip(references, t)), references).items()
                   if k in ("BLEU-4", "CIDEr", "SPICE_approx_100")} for p, t in texts.items()}
    print(json.dumps({"machine": machine_summary(), "threads": 1, "paths": len(episodes), "beam": args.beam,
                      "seconds_per_path": {p: [round(x, 4) for x in s] for p, s in seconds.items()},
                      "fp32_over_bf16": round(best["fp32"] / best["bf16"], 2), "same_text": round(same, 3),
                      "text_scores": quality}))


if __name__ == "__main__":
    main()
