"""`crossmap train --phase dbt`: the DBT config (from its flags or run.json) and its dispatch
(torch imported only to run).

  crossmap train --phase dbt --world DIR --out DIR [--dbt-config small|ablation|study|tiny]
                 [--variant dbt|type1|type2|bt] [--lam 20] [--frozen-o-a] [--speaker-gt-paths] [--human-fraction F] [--seed N]
                 [--max-minutes M] [--resume]

Every field of DBTConfig is a flag (commands/config_flags.py; `--dbt-epochs` sets epochs,
`--frozen-o-a` sets mutual false); --max-minutes, --resume, --device, --threads, --no-progress mean
what they mean for `crossmap train`. A flag of another phase (--config, --model, --updates, ...)
is refused by name.
"""

from __future__ import annotations

import argparse
import json

from crossmap_ros.commands.config_flags import field_flags, given_fields
from crossmap_ros.commands.resume_rule import apply_on_resume, record_history
from crossmap_ros.train.dbt.config import DBTConfig, dbt_preset
from crossmap_ros.train.run_folder import saved_run


CMS_FIELDS = ("mutual", "speaker_gt_paths", "speaker_masks", "speaker_features")
"""DBTConfig fields that only DBT's CMS reads: their flags are refused for the other variants."""


def run_dbt(args: argparse.Namespace) -> int:
    """Build the config (or reload it on --resume) and run."""
    from crossmap_ros.train.dbt.run import DBTRun

    saved = saved_run(args.out, args.resume)
    given = given_fields(args, "dbt")
    changes: dict[str, list] = {}
    if saved is not None:
        config, changes = apply_on_resume(DBTConfig.from_dict(saved["dbt_config"]), given, args.out,
                                          field_flags("dbt"))
    else:
        variant = given.get("variant", "dbt")
        named = [field_flags("dbt")[f] for f in CMS_FIELDS if f in given]  # mutual: only --frozen-o-a sets it
        if variant != "dbt" and named:
            raise SystemExit(f"crossmap train: {', '.join(named)} change the CMS of --variant dbt; "
                             f"--variant {variant} has no CMS (BT-only's separate speaker reads raw actions, causal masks)")
        config = dbt_preset(args.dbt_config or "small", **given)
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
