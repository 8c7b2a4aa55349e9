"""`crossmap export-model`: a trained CMT and its speaker become the shipped model, with its card.

  crossmap export-model --checkpoint RUN/best --speaker SPEAKER_RUN/speaker --world artifacts/world \
      --out crossmap_ros/crossmap_ros/weights/embedded \
      --command "crossmap train --world artifacts/world --config small --out RUN" \
      --command "crossmap train --phase speaker --world artifacts/world --cmt RUN/best --out SPEAKER_RUN"

writes OUT/cmt/ and OUT/speaker/ as compact checkpoints (fp16 storage by default, no frozen MiniLM
word table: model/export.py), then measures the exported pair on the full val splits and writes
OUT/metrics.json and the model card OUT/MODEL.md (train/model_card.py). --command gives the
training commands for the card (repeatable); --commit the commit they ran at (default: HEAD).
OUT is replaced only when everything succeeded.

  crossmap export-model --step-graph --checkpoint DIR

writes only DIR/step.onnx, the CMT's robot step for ONNX Runtime (model/onnx_step.py), for any
CMT checkpoint; the navigator then runs the faster of it and torch.
"""

from __future__ import annotations

import argparse
import json
import shlex
from pathlib import Path


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("export-model", help="export a trained CMT + speaker as the shipped model",
                                   description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--checkpoint", type=Path, required=True, help="CMT checkpoint folder (a run's best/)")
    parser.add_argument("--speaker", type=Path, help="speaker checkpoint folder (default CHECKPOINT/speaker)")
    parser.add_argument("--step-graph", action="store_true",
                        help="only write CHECKPOINT/step.onnx (the robot step for ONNX Runtime); no --world or --out")
    parser.add_argument("--world", type=Path, help="the world the card's metrics are measured on")
    parser.add_argument("--out", type=Path, help="folder to write (cmt/, speaker/, MODEL.md)")
    parser.add_argument("--dtype", default="float16", choices=("float16", "float32"), help="weight storage")
    parser.add_argument("--command", action="append", default=[], dest="commands",
                        help="a command that trained the model, for the card (repeatable)")
    parser.add_argument("--commit", help="git commit the training ran at (default: the current HEAD)")
    parser.add_argument("--provenance-from", type=Path, metavar="METRICS_JSON",
                        help="re-export already exported weights (e.g. the shipped model): keep the training "
                             "commands, commit and runs of this earlier card's metrics.json for each part (cmt, "
                             "speaker) whose weights are unchanged, re-measure the rest; a new part's come "
                             "from --command, --commit and its run folder")
    parser.add_argument("--beam", type=int, default=3, help="speaker beam size for the card's metrics")
    parser.add_argument("--device", default="cpu")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    if args.step_graph:
        return write_step_graph(args.checkpoint)
    if args.world is None or args.out is None:
        raise ValueError("export-model needs --world and --out (or --step-graph)")
    from crossmap_ros.model.export import export_pair
    from crossmap_ros.outputs import atomic_dir, check_output_dir
    from crossmap_ros.train.model_card import carry_training_provenance, measure, provenance, render_card

    speaker = args.speaker or args.checkpoint / "speaker"
    check_output_dir(args.out)
    with atomic_dir(args.out) as tmp:
        export_pair(args.checkpoint, speaker, tmp, args.dtype)
        print(f"[export] exported {args.checkpoint} + {speaker} ({args.dtype}); measuring", flush=True)
        metrics = measure(tmp, args.world, args.device, args.beam, log=lambda line: print(f"[export] {line}", flush=True))
        prov = provenance(args.checkpoint, speaker, args.world, tmp, args.commands or ["(not given)"], args.commit)
        if args.provenance_from is not None:
            prov = carry_training_provenance(prov, args.provenance_from)
        prov["export_command"] = shlex.join([
            "crossmap", "export-model", "--checkpoint", str(args.checkpoint), "--speaker", str(speaker),
            "--world", str(args.world), "--out", str(args.out), "--dtype", args.dtype, "--beam", str(args.beam),
            *(item for command in args.commands for item in ("--command", command)),
            *(("--commit", args.commit) if args.commit else ()),
            *(("--provenance-from", str(args.provenance_from)) if args.provenance_from is not None else ())])
        (tmp / "metrics.json").write_text(json.dumps({"provenance": prov, "metrics": metrics}, indent=1) + "\n")
        (tmp / "MODEL.md").write_text(render_card(prov, metrics))
    print(f"[export] wrote {args.out}: cmt/, speaker/, metrics.json, MODEL.md")
    return 0


def write_step_graph(checkpoint: Path) -> int:
    """CHECKPOINT/step.onnx for the CMT in CHECKPOINT."""
    from crossmap_ros.model.checkpoint import load_model
    from crossmap_ros.model.onnx_step import export_step_file

    path = export_step_file(load_model(checkpoint), checkpoint)
    print(f"[export] wrote {path} ({path.stat().st_size / 1e6:.1f} MB)")
    return 0
