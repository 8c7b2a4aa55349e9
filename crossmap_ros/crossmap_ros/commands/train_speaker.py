"""`crossmap train --phase speaker`: the speaker config (from its flags or run.json) and its dispatch
(torch imported only to run).

  crossmap train --phase speaker --world DIR --out DIR --cmt CMT_CHECKPOINT
                 [--speaker-features cmt_o_a|raw_actions] [--speaker-masks alternating|causal]
                 [--speaker-scene] [--speaker-size small|paper|tiny]
                 [--updates 2000] [--eval-every 250] [--max-minutes M] [--resume]

Every field of SpeakerRunConfig is a flag (commands/config_flags.py; `--speaker-features`, `--speaker-scene`,
`--speaker-masks` and `--speaker-size` set features, node_scene, mask_schedule and size); --max-minutes,
--resume, --device, --threads, --no-progress mean what they mean for `crossmap train`. A flag of
another phase is refused by name. Then `crossmap describe --checkpoint CMT_CHECKPOINT --speaker DIR/speaker ...`.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from crossmap_ros.commands.config_flags import field_flags, given_fields
from crossmap_ros.commands.resume_rule import apply_on_resume, record_history
from crossmap_ros.train.run_folder import saved_run
from crossmap_ros.train.speaker.config import SpeakerRunConfig


def run_speaker(args: argparse.Namespace) -> int:
    """Build the config (or reload it on --resume) and run."""
    from crossmap_ros.train.speaker.run import SpeakerRun

    cmt = args.cmt
    saved = saved_run(args.out, args.resume)
    given = given_fields(args, "speaker")
    changes: dict[str, list] = {}
    if saved is not None:  # --updates may extend a finished run, or end a time-boxed one where it is
        config, changes = apply_on_resume(SpeakerRunConfig.from_dict(saved["speaker_config"]), given, args.out,
                                          field_flags("speaker"))
        cmt = Path(saved["cmt"]) if saved.get("cmt") else None
    else:
        config = SpeakerRunConfig(**given)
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
