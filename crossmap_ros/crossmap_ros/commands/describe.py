"""`crossmap describe`: write an instruction for a path with a trained CMT + CrossMap Speaker.

  crossmap describe --checkpoint C --world DIR --path v1,v2,... [--speaker S] [--beam N]
  crossmap describe --checkpoint C --world DIR --split val_unseen --path-id 17   (also prints
                                                                                  the human ones)
  crossmap describe --checkpoint C --world DIR --split val_unseen --all --out FILE.json
      every path of the split, written as an R2R file whose instructions are the speaker's: a
      navigator evaluated on it (as split R2R_<name>.json of a world) tells how followable they are

C is a CMT checkpoint folder (a DBT run's cmt/); the speaker defaults to C/speaker, which is where
`crossmap train --phase dbt` puts the CMS it trained with that CMT. Without --checkpoint the
shipped navigator and speaker are used (crossmap_ros/weights/embedded, model/shipped.py). The scan is the one
that holds every node of the path (`World.scan_of`) unless --scan names it. Unknown nodes and steps that are not
edges are errors.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from crossmap_ros.model.decoding import BEAM_SIZE


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("describe", help="describe a path in words (CMT + CrossMap Speaker)",
                                   description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--checkpoint", type=Path,
                        help="CMT checkpoint folder (a DBT run's cmt/; default: the shipped model)")
    parser.add_argument("--speaker", type=Path,
                        help="speaker checkpoint folder (default: CHECKPOINT/speaker, or the shipped speaker)")
    parser.add_argument("--world", required=True, type=Path, help="world directory")
    which = parser.add_mutually_exclusive_group(required=True)
    which.add_argument("--path", help="comma-separated node (viewpoint) ids, start first")
    which.add_argument("--path-id", help="path_id of an episode of --split (prints its human instructions too)")
    which.add_argument("--all", action="store_true", help="every path of --split, into the R2R file --out")
    parser.add_argument("--out", type=Path, help="with --all: the R2R JSON file to write")
    parser.add_argument("--split", default="val_unseen", help="split of --path-id (default val_unseen)")
    parser.add_argument("--scan", help="scan of --path (default: the one scan that holds all its nodes)")
    parser.add_argument("--heading", type=float,
                        help="robot heading at the first node, radians (default: the heading of the episode "
                             "with this path, else 0 = facing +y)")
    parser.add_argument("--beam", type=int, default=BEAM_SIZE, help="beam size (1 = greedy)")
    parser.add_argument("--no-repeat-ngram", type=int, default=None,
                        help="forbid repeating any subword n-gram (0: off; default model/describe.py's)")
    parser.add_argument("--length-penalty", type=float, default=None,
                        help="beam pick divides log-probability by length**P (default model/describe.py's)")
    parser.add_argument("--device", default="cpu")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from crossmap_ros.model.describe import (
        LENGTH_PENALTY, NO_REPEAT_NGRAM, UNKNOWN_HEADING, PathDescriber, episode_heading,
    )
    from crossmap_ros.model.shipped import resolve_checkpoints
    from crossmap_ros.outputs import check_output_file
    from crossmap_ros.world.world import World

    if args.beam < 1:
        raise ValueError("--beam must be >= 1")
    if args.all != (args.out is not None):
        raise ValueError("--all and --out go together")
    if args.out is not None:
        check_output_file(args.out)
    world = World.load(args.world)
    cmt, speaker = resolve_checkpoints(args.checkpoint, args.speaker)
    describer = PathDescriber.from_checkpoints(
        cmt, speaker, args.device,
        NO_REPEAT_NGRAM if args.no_repeat_ngram is None else args.no_repeat_ngram,
        LENGTH_PENALTY if args.length_penalty is None else args.length_penalty)
    if args.all:
        return _describe_split(describer, world, args.split, args.beam, args.out)
    human: list[str] = []
    heading = args.heading
    if args.path_id is not None:
        episodes = [ep for ep in world.split(args.split) if str(ep.path_id) == args.path_id]
        if not episodes:
            raise ValueError(f"no path_id {args.path_id} in split {args.split}")
        ep = episodes[0]
        path, scan, human = list(ep.path), ep.scan, list(ep.instructions)
        heading = ep.heading if heading is None else heading
    else:
        path = [p.strip() for p in args.path.split(",") if p.strip()]
        if not path:
            raise ValueError("--path names no nodes")
        scan = args.scan or world.scan_of(path)
    if heading is None:
        heading = episode_heading(world, scan, path)
    text = describer.describe(world, scan, path, beam_size=args.beam, heading=heading)
    print(json.dumps({"scan": scan, "path": path, "heading": UNKNOWN_HEADING if heading is None else heading,
                      "instruction": text, "human": human}, indent=1))
    return 0


def _describe_split(describer, world, split: str, beam: int, out: Path, batch: int = 32) -> int:
    """One speaker instruction per path of `split` (same path ids, headings and distances)."""
    from tqdm import tqdm

    from crossmap_ros.world.r2r import save_r2r

    episodes = world.split(split)
    texts: list[str] = []
    for start in tqdm(range(0, len(episodes), batch), desc=f"describe {split}", unit="batch", mininterval=5.0):
        texts += describer.describe_episodes(world, episodes[start:start + batch], beam, batch)
    labeled = [ep.with_instructions([text]) for ep, text in zip(episodes, texts)]
    save_r2r(out, labeled)  # atomic: an interrupted run leaves no torn file
    print(json.dumps({"split": split, "paths": len(labeled), "out": str(out)}))
    return 0
