"""`crossmap train`: train a CMT or Seq2Seq policy on a world (one process, or DDP via torchrun).

  crossmap train --world DIR --config small --out DIR [--model cmt|seq2seq]
                 [--ablation none|no_language|no_vision] [--epochs N | --updates N]
                 [--max-minutes M] [--resume] [--nproc 2]
  crossmap train --phase dbt ...      double back-translation and its ablations (commands/train_dbt.py)
  crossmap train --phase speaker ...  a speaker alone, for a trained CMT (commands/train_speaker.py)

`--nproc N` re-launches the same command under `torchrun --standalone --nproc_per_node N`
(gloo on CPU, nccl on GPU); `python -m crossmap_ros.commands.train ...` is the torchrun entry point,
so train/ never imports the CLI.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import subprocess
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from crossmap_ros.commands.config_flags import add_config_flags, field_flags, given_fields, resume_help
from crossmap_ros.commands.resume_rule import apply_on_resume, record_history
from crossmap_ros.model.registry import MODEL_KINDS as REGISTRY
from crossmap_ros.outputs import check_output_dir
from crossmap_ros.train.config import ABLATIONS, MODEL_KINDS, PRESETS, TrainConfig, preset
from crossmap_ros.train.dbt.config import DBT_PRESETS
from crossmap_ros.train.run_folder import saved_run


PHASES = ("nav", "dbt", "speaker")
PHASE_ONLY = {"config": ("--config", "nav"), "model": ("--model", "nav"), "ablation": ("--ablation", "nav"),
              "epochs": ("--epochs", "nav"), "model_set": ("--model-set", "nav"),
              "dbt_config": ("--dbt-config", "dbt"), "cmt": ("--cmt", "speaker")}
"""The flags that set no config field, by argparse dest: (flag, the one phase that reads it)."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--world", required=True, type=Path, help="world directory (crossmap world make)")
    parser.add_argument("--out", required=True, type=Path, help="run folder: logs, checkpoints, results")
    parser.add_argument("--phase", default="nav", choices=PHASES,
                        help="nav: pre-train + fine-tune one policy; dbt: CMT + CMS by double "
                             "back-translation, or one of its ablations (--variant); speaker: a "
                             "speaker alone, for a trained CMT (--cmt)")
    parser.add_argument("--config", choices=sorted(PRESETS), help="nav training preset (default small)")
    parser.add_argument("--dbt-config", choices=sorted(DBT_PRESETS), help="dbt preset (default small)")
    parser.add_argument("--model", choices=MODEL_KINDS, help="nav: navigation model (default cmt)")
    parser.add_argument("--ablation", choices=ABLATIONS, help="nav: input ablation (default none)")
    parser.add_argument("--cmt", type=Path, help="speaker: trained CMT checkpoint whose o_a the CMS reads")
    length = parser.add_mutually_exclusive_group()
    length.add_argument("--epochs", type=float, help="nav: total epochs over the training instructions "
                        "(sets --updates)")
    parser.add_argument("--model-set", action="append", default=[], metavar="FIELD=VALUE", type=_model_setting,
                        help="nav: set a field of the model config (e.g. dropout=0.3, env_dropout=0.2; VALUE "
                             "is read as JSON, else as text); repeatable")
    parser.add_argument("--max-minutes", type=float, help="stop cleanly (with a checkpoint) after this much "
                        "training time; SIGTERM and SIGINT stop alike")
    parser.add_argument("--resume", action="store_true", help=resume_help())
    parser.add_argument("--device", default="cpu", help="torch device: cpu, cuda, cuda:1, mps ...")
    parser.add_argument("--threads", type=int, default=1, help="torch threads per process (1 is fastest here)")
    parser.add_argument("--nproc", type=int, default=1, help="data-parallel processes (torchrun; nav only)")
    parser.add_argument("--no-progress", action="store_true", help="no tqdm bar")
    config = parser.add_argument_group(
        "config fields", "each sets the field of the phase's config named in brackets (TrainConfig for nav, "
        "DBTConfig for dbt, SpeakerRunConfig for speaker); a flag of another phase is refused")
    add_config_flags(config, {"updates": length})


def _model_setting(text: str) -> tuple[str, Any]:
    name, sep, value = text.partition("=")
    if not sep or not name:
        raise argparse.ArgumentTypeError(f"expected FIELD=VALUE, got {text!r}")
    try:
        return name, json.loads(value)
    except json.JSONDecodeError:
        return name, value


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("train", help="train a navigation policy (CMT or Seq2Seq)",
                                   description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_arguments(parser)
    parser.set_defaults(func=run)


def _count_instructions(world: Path) -> int:
    data = json.loads((world / "r2r" / "R2R_train.json").read_text())
    return sum(len(item["instructions"]) for item in data)


def resolve_config(args: argparse.Namespace) -> tuple[TrainConfig, str, str, dict[str, list[Any]]]:
    """The run's config, model, ablation and the changes a resume made: from run.json when
    resuming (under commands/resume_rule.py's rule), else preset + flags."""
    run = saved_run(args.out, args.resume)
    given = given_fields(args, "nav")
    max_tokens = given.pop("max_tokens", None)
    changes: dict[str, list[Any]] = {}
    if run is not None:
        config, model, ablation = TrainConfig.from_dict(run["train_config"]), run["model"], run["ablation"]
        for flag, chosen, recorded in (("--model", args.model, model), ("--ablation", args.ablation, ablation)):
            if chosen is not None and chosen != recorded:
                raise ValueError(f"{flag} {chosen}: the run in {args.out} was started with {recorded}")
        if args.epochs is not None:
            given["updates"] = _epochs_to_updates(args, config.batch_size)
        config, changes = apply_on_resume(config, given, args.out,
                                          {**field_flags("nav"), "updates": "--updates/--epochs"})
    else:
        config, model, ablation = preset(args.config or "small"), args.model or "cmt", args.ablation or "none"
        for name, value in given.items():
            setattr(config, name, value)
        if args.epochs is not None:
            config.updates = _epochs_to_updates(args, config.batch_size)
    if max_tokens is not None:
        if run is not None and config.max_tokens != max_tokens:
            raise ValueError(f"--max-tokens {max_tokens}: the run in {args.out} was started with "
                             f"{config.max_tokens}")
        config.model_overrides["max_tokens"] = max_tokens
    for name, value in args.model_set:
        known = {f.name for f in dataclasses.fields(REGISTRY[model].config_class)}
        if name not in known:
            raise ValueError(f"--model-set {name}=...: {model} configs have no field {name!r} (known: "
                             f"{', '.join(sorted(known))})")
        if run is not None and config.model_overrides.get(name, value) != value:
            raise ValueError(f"--model-set {name}={value!r}: the run in {args.out} was started with "
                             f"{config.model_overrides[name]!r}")
        config.model_overrides[name] = value
    # pretrain_updates stays as asked even when the run is shorter (then every update pre-trains),
    # so a resume that extends the run reaches the same phase boundary as an uninterrupted run.
    return config.validate(), model, ablation, changes


def _epochs_to_updates(args: argparse.Namespace, batch_size: int) -> int:
    world_size = int(os.environ.get("WORLD_SIZE", args.nproc))
    return math.ceil(args.epochs * _count_instructions(args.world) / (batch_size * world_size))


def run(args: argparse.Namespace) -> int:
    check_output_dir(args.out)  # before any work, in every phase
    refuse_foreign_flags(args)
    if (args.nproc > 1 or int(os.environ.get("WORLD_SIZE", "1")) > 1) and args.phase != "nav":
        # Their loops have no ranks: under torchrun each process would run the whole phase into
        # the same folder (two interleaved runs, results printed twice).
        raise ValueError(f"--nproc {args.nproc}: only the nav phase trains data-parallel; --phase {args.phase} "
                         "runs in one process")
    if args.nproc > 1 and "WORLD_SIZE" not in os.environ:
        return _relaunch(args.nproc)
    if args.phase == "dbt":
        from crossmap_ros.commands.train_dbt import run_dbt

        return run_dbt(args)
    if args.phase == "speaker":
        from crossmap_ros.commands.train_speaker import run_speaker

        return run_speaker(args)
    from crossmap_ros.train.trainer import RunOptions, train

    config, model, ablation, changes = resolve_config(args)
    if int(os.environ.get("RANK", "0")) == 0:
        record_history(args.out, changes)
    options = RunOptions(world=args.world, out=args.out, model=model, ablation=ablation, device=args.device,
                         resume=args.resume, max_minutes=args.max_minutes, threads=args.threads,
                         progress=not args.no_progress)
    summary = train(config, options)
    if int(os.environ.get("RANK", "0")) == 0:
        print(json.dumps(summary["splits"], indent=1))
    return 0


def refuse_foreign_flags(args: argparse.Namespace) -> None:
    """A flag the chosen phase does not read is refused by name, not silently ignored."""
    for dest, (flag, phase) in PHASE_ONLY.items():
        if getattr(args, dest) not in (None, []) and args.phase != phase:
            raise ValueError(f"{flag}: a --phase {phase} flag; --phase {args.phase} does not read it")
    given_fields(args, args.phase)


def _relaunch(nproc: int) -> int:
    """Run this same `train` command under torchrun with `nproc` processes."""
    argv = sys.argv[sys.argv.index("train") + 1:]
    argv = [a for i, a in enumerate(argv) if a != "--nproc" and (i == 0 or argv[i - 1] != "--nproc")]
    argv = [a for a in argv if not a.startswith("--nproc=")]
    cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone", f"--nproc_per_node={nproc}",
           "-m", "crossmap_ros.commands.train", *argv]
    # `-m` puts the working directory first on sys.path; from the repository root its
    # crossmap_ros/ (the ROS package folder) would shadow the Python package.
    return subprocess.call(cmd, env={**os.environ, "PYTHONSAFEPATH": "1"})


def main(argv: Sequence[str] | None = None) -> int:
    """Entry of `python -m crossmap_ros.commands.train` (what torchrun starts in every process)."""
    parser = argparse.ArgumentParser(prog="python -m crossmap_ros.commands.train", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    add_arguments(parser)
    return run(parser.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
