"""How followable are a speaker's instructions? A trained navigator walks them instead of the human ones.

  .venv/bin/python bench/speaker_followability.py --navigator artifacts/runs/cmt_small_dagger/best \
      --speaker cms=artifacts/runs/cmt_small_dagger/best:artifacts/runs/speaker_cms_dagger/speaker \
      --speaker raw=artifacts/runs/cmt_small_dagger/best:artifacts/runs/speaker_raw/speaker

Each --speaker NAME=CMT:SPEAKER labels every path of --split with `crossmap describe --all`; the
navigator is then scored (`crossmap eval --checkpoint`) on the human split and on each labeled
copy, in a linked world under --work (symlinks to the world's files: nothing is copied; the
navigator's result on the human split is reused from --work when it is there). Text
metrics say how close the words are to a human's; this says whether they still lead to the goal
(Speaker-Follower's view of a speaker). Prints a markdown table; the JSON files stay in --work.
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
METRICS = ("SR", "SPL", "NE", "nDTW", "count")


def crossmap(*args: str) -> None:
    exe = shutil.which("crossmap") or str(Path(sys.executable).with_name("crossmap"))
    subprocess.run([exe, *args], check=True, cwd=REPO, stdout=subprocess.DEVNULL)


def linked_world(world: Path, work: Path) -> Path:
    """A world folder whose entries link to `world`'s, with its own r2r/ for the labeled splits."""
    linked = work / "world"
    (linked / "r2r").mkdir(parents=True, exist_ok=True)
    for entry in world.iterdir():
        target = linked / entry.name
        if entry.name != "r2r" and not target.exists():
            target.symlink_to(entry.resolve())
    for entry in (world / "r2r").iterdir():
        target = linked / "r2r" / entry.name
        if not target.exists():
            target.symlink_to(entry.resolve())
    return linked


def score(navigator: Path, world: Path, split: str, work: Path, reuse: bool = False) -> dict[str, float]:
    """The navigator's aggregate metrics on `split`; `reuse`: an earlier result in --work for it."""
    out = work / f"trajectories_{split}.json"
    metrics = out.with_suffix(".metrics.json")
    if not (reuse and metrics.is_file() and json.loads(metrics.read_text()).get("agent") == str(navigator)):
        crossmap("eval", "--checkpoint", str(navigator), "--world", str(world), "--split", split, "--out", str(out))
    return json.loads(metrics.read_text())["aggregate"]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--navigator", type=Path, required=True, help="CMT/Seq2Seq checkpoint that follows")
    parser.add_argument("--speaker", action="append", required=True, metavar="NAME=CMT:SPEAKER")
    parser.add_argument("--world", type=Path, default=REPO / "artifacts" / "world")
    parser.add_argument("--split", default="val_unseen")
    parser.add_argument("--beam", default="3")
    parser.add_argument("--work", type=Path, default=REPO / "artifacts" / "followability")
    args = parser.parse_args()
    world = linked_world(args.world, args.work)
    rows = {"human": score(args.navigator, world, args.split, args.work, reuse=True)}
    for spec in args.speaker:
        name, _, checkpoints = spec.partition("=")
        cmt, _, speaker = checkpoints.partition(":")
        if not (name and cmt and speaker):
            raise SystemExit(f"--speaker {spec!r}: expected NAME=CMT_DIR:SPEAKER_DIR")
        split = f"{args.split}_{name}"
        crossmap("describe", "--checkpoint", cmt, "--speaker", speaker, "--world", str(world), "--split",
                 args.split, "--all", "--out", str(world / "r2r" / f"R2R_{split}.json"), "--beam", args.beam)
        (world / "r2r" / f"scans_{split}.txt").write_text((args.world / "r2r" / f"scans_{args.split}.txt").read_text())
        rows[name] = score(args.navigator, world, split, args.work)
    print(f"navigator {args.navigator}, {args.split}, speaker beam {args.beam}\n")
    print("| instructions | " + " | ".join(METRICS) + " |")
    print("|---|" + "---|" * len(METRICS))
    for name, metrics in rows.items():
        print(f"| {name} | " + " | ".join(f"{metrics[m]:.3f}" if m != "count" else str(metrics[m]) for m in METRICS) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
