"""`crossmap train --phase dbt`: the DBT flags and their dispatch (torch imported only to run).

  crossmap train --phase dbt --world DIR --out DIR [--dbt-config small|ablation|tiny]
                 [--variant dbt|type1|type2|bt] [--lam 20] [--frozen-o-a] [--speaker-gt-paths] [--human-fraction F] [--seed N]
                 [--max-minutes M] [--resume]

The shared flags (--world, --out, --seed, --batch-size, --lr, --finetune-teacher-mix,
--finetune-teacher-weight, --max-minutes, --resume, --device, --precision, --threads, --no-progress) mean
what they mean for `crossmap train`; --config, --model, --ablation,
--updates and the other navigation-only flags are ignored in this phase.
"""

from __future__ import annotations

import argparse
import json

from crossmap_ros.commands.resume_rule import apply_on_resume, record_history
from crossmap_ros.train.dbt.config import DBT_PRESETS, VARIANTS, DBTConfig, dbt_preset
from crossmap_ros.train.run_folder import saved_run

PHASES = ("nav", "dbt", "speaker")
FLAGS = {"epochs": "--dbt-epochs", "mutual": "--frozen-o-a", "speaker_gt_paths": "--speaker-gt-paths"}
"""The flag a user types for the DBT config fields whose names differ from it."""


def add_dbt_arguments(parser: argparse.ArgumentParser) -> None:
    group = parser.add_argument_group("double back-translation (--phase dbt)")
    group.add_argument("--phase", default="nav", choices=PHASES,
                       help="nav: pre-train + fine-tune one policy; dbt: CMT + CMS by double "
                            "back-translation, or one of its ablations (--variant); speaker: a "
                            "speaker alone, for a trained CMT (--cmt)")
    group.add_argument("--dbt-config", default="small", choices=sorted(DBT_PRESETS), help="DBT preset")
    group.add_argument("--variant", choices=VARIANTS,
                       help="dbt (full CMT; the default), type1 (no DBT, no path masking), type2 (no DBT), "
                            "bt (BT-only: separate speaker, one augmentation)")
    group.add_argument("--lam", type=float, help="SPICE_approx threshold lambda on 0..100 (default 20)")
    group.add_argument("--dbt-epochs", type=int, help="DBT epochs after pre-training")
    group.add_argument("--frozen-o-a", action="store_true",
                       help="dbt: read o_a without gradient, so the speaker's loss never reaches "
                            "the CMT (default: mutual training through o_a)")
    group.add_argument("--speaker-gt-paths", action="store_true",
                       help="dbt: in fine-tuning the CMS also learns from the batch's reference paths, "
                            "beside the CMT's own successful rollouts (default: those alone, as the paper)")
    group.add_argument("--human-fraction", type=_fraction, metavar="F",
                       help="low-resource regime: keep this share (0 < F <= 1) of the human train "
                            "instructions, as a fixed subset of whole paths (the same for every variant "
                            "and seed); the other train paths become unlabeled paths for the speaker "
                            "(default 1: all)")


def _fraction(text: str) -> float:
    value = float(text)
    if not 0.0 < value <= 1.0:
        raise argparse.ArgumentTypeError(f"need 0 < F <= 1, got {text}")
    return value


def run_dbt(args: argparse.Namespace) -> int:
    """Build the config (or reload it on --resume) and run."""
    from crossmap_ros.train.dbt.run import DBTRun

    saved = saved_run(args.out, args.resume)
    overrides = {"variant": args.variant, "seed": args.seed, "batch_size": args.batch_size,
                 "lr": args.lr, "lam": args.lam, "epochs": args.dbt_epochs,
                 "finetune_teacher_mix": args.finetune_teacher_mix,
                 "finetune_teacher_weight": args.finetune_teacher_weight,
                 "mutual": False if args.frozen_o_a else None, "human_fraction": args.human_fraction,
                 "speaker_gt_paths": True if args.speaker_gt_paths else None, "precision": args.precision}
    changes: dict[str, list] = {}
    if saved is not None:
        config, changes = apply_on_resume(DBTConfig.from_dict(saved["dbt_config"]), overrides, args.out, FLAGS)
    else:
        variant = args.variant or "dbt"
        if variant != "dbt" and (args.frozen_o_a or args.speaker_gt_paths):
            raise SystemExit(f"crossmap train: --frozen-o-a and --speaker-gt-paths change the CMS of "
                             f"--variant dbt; --variant {variant} has no CMS")
        config = dbt_preset(args.dbt_config, **{k: v for k, v in overrides.items() if v is not None})
    record_history(args.out, changes)
    run = DBTRun(config, args.world, args.out, device=args.device, resume=args.resume,
                 max_minutes=args.max_minutes, progress=not args.no_progress, threads=args.threads)
    results = run.run()
    if results:
        print(json.dumps({k: results[k] for k in ("navigation", "speaker")}, indent=1))
    else:
        print(json.dumps({"stopped_at_update": run.counters.update, "resume": "add --resume",
                          "config": config.to_dict()}, indent=1))
    return 0
