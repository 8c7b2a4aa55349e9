"""Where along the reference path agents go wrong, and whether route length follows the instruction.

  crossmap bench path_following RUN_OR_FILE [RUN_OR_FILE ...] [--world DIR] [--split val_unseen] [--json]

Each argument is an R2R trajectory file or a run folder (its trajectories_<split>.json, written by
`crossmap train` after the full-split evaluation). See crossmap_ros/eval/path_following.py for what
each column means. Reads files only: no model runs.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from crossmap_ros.eval.path_following import OUTCOMES, path_following
from crossmap_ros.eval.trajectories import index_instructions, load_submission
from crossmap_ros.world.world import World


def trajectory_file(source: Path, split: str) -> Path:
    """The trajectory file of a run folder, or the file itself."""
    path = source / f"trajectories_{split}.json" if source.is_dir() else source
    if not path.is_file():
        raise SystemExit(f"path_following: {path} does not exist (run the full-split evaluation first)")
    return path


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("sources", nargs="+", type=Path, help="trajectory files or run folders")
    parser.add_argument("--world", type=Path, default=Path("artifacts/world"))
    parser.add_argument("--split", default="val_unseen")
    parser.add_argument("--steps", type=int, default=6, help="reference moves to tabulate")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    by_instr = index_instructions(World.load(args.world).split(args.split))
    rows = {str(s): path_following(load_submission(trajectory_file(s, args.split)), by_instr) for s in args.sources}
    if args.json:
        print(json.dumps({"world": str(args.world), "split": args.split,
                          "rows": {name: row.to_json() for name, row in rows.items()}}, indent=1))
        return 0
    steps = range(1, args.steps + 1)
    lengths = sorted({k for row in rows.values() for k in row.moves_by_reference_length})
    print(f"world {args.world}, split {args.split}")
    header = (["run", "instructions", *OUTCOMES] + [f"step {j} acc" for j in steps]
              + [f"stop before move {j}" for j in steps] + [f"moves (ref {k})" for k in lengths]
              + ["mean moves", "length slope", "length corr"])
    print("| " + " | ".join(header) + " |")
    print("|---" * len(header) + "|")
    for name, row in rows.items():
        cells = [name, str(row.instructions)]
        cells += [f"{row.outcomes[o] / row.instructions:.3f}" for o in OUTCOMES]
        cells += [f"{row.step_accuracy[j]:.2f}" if j in row.step_accuracy else "-" for j in steps]
        cells += [str(row.stopped_on_path.get(j, "-")) for j in steps]
        cells += [f"{row.moves_by_reference_length[k]:.2f}" if k in row.moves_by_reference_length else "-"
                  for k in lengths]
        cells += [f"{row.mean_moves:.2f}", f"{row.length_slope:.2f}", f"{row.length_correlation:.2f}"]
        print("| " + " | ".join(cells) + " |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
