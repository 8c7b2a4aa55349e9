"""`crossmap train --phase speaker`: the speaker flags and their dispatch (torch imported only to run).

  crossmap train --phase speaker --world DIR --out DIR --cmt CMT_CHECKPOINT
                 [--speaker-features cmt_o_a|raw_actions] [--speaker-masks alternating|causal]
                 [--speaker-size small|paper|tiny]
                 [--updates 2000] [--eval-every 250] [--max-minutes M] [--resume]

The shared flags (--world, --out, --updates, --eval-every, --checkpoint-every, --batch-size, --lr,
--seed, --max-minutes, --resume, --device, --precision, --threads, --no-progress) mean what they mean for
`crossmap train`. Then `crossmap describe --checkpoint CMT_CHECKPOINT --speaker DIR/speaker ...`.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from crossmap_ros.commands.resume_rule import apply_on_resume, record_history
from crossmap_ros.train.run_folder import saved_run
from crossmap_ros.train.speaker.config import FEATURES, MASK_SCHEDULES, SPEAKER_SIZES, SpeakerRunConfig


def add_speaker_arguments(parser: argparse.ArgumentParser) -> None:
    group = parser.add_argument_group("speaker alone (--phase speaker)")
    group.add_argument("--cmt", type=Path, help="trained CMT checkpoint whose o_a the CMS reads")
    group.add_argument("--speaker-features", choices=FEATURES,
                       help="cmt_o_a (the default): the CMS (alternating masks); raw_actions: Speaker-Follower style")
    group.add_argument("--speaker-masks", choices=MASK_SCHEDULES,
                       help="alternating: causal and bidirectional masks on alternate updates; causal: "
                            "every update causal (default: alternating for cmt_o_a, causal for raw_actions)")
    group.add_argument("--speaker-size", choices=SPEAKER_SIZES, help="speaker size (default small)")
    group.add_argument("--eval-paths", type=int, help="paths per val split in periodic evaluation")


def run_speaker(args: argparse.Namespace) -> int:
    """Build the config (or reload it on --resume) and run."""
    from crossmap_ros.train.speaker.run import SpeakerRun

    cmt = args.cmt
    saved = saved_run(args.out, args.resume)
    overrides = {"features": args.speaker_features,
                 "mask_schedule": args.speaker_masks, "size": args.speaker_size, "updates": args.updates,
                 "eval_every": args.eval_every, "eval_paths": args.eval_paths,
                 "checkpoint_every": args.checkpoint_every, "batch_size": args.batch_size,
                 "lr": args.lr, "seed": args.seed, "precision": args.precision, "max_tokens": args.max_tokens}
    changes: dict[str, list] = {}
    if saved is not None:  # --updates may extend a finished run, or end a time-boxed one where it is
        config, changes = apply_on_resume(SpeakerRunConfig.from_dict(saved["speaker_config"]), overrides, args.out,
                                          {"features": "--speaker-features", "size": "--speaker-size",
                                           "mask_schedule": "--speaker-masks"})
        cmt = Path(saved["cmt"]) if saved.get("cmt") else None
    else:
        config = SpeakerRunConfig(**{k: v for k, v in overrides.items() if v is not None})
    record_history(args.out, changes)
    run = SpeakerRun(config, args.world, args.out, cmt, device=args.device, resume=args.resume,
                     max_minutes=args.max_minutes, progress=not args.no_progress, threads=args.threads)
    results = run.run()
    if results:
        print(json.dumps(results["speaker"], indent=1))
    else:
        print(json.dumps({"stopped_at_update": run.counters.update, "resume": "add --resume",
                          "config": config.to_dict()}, indent=1))
    return 0
