"""How followable are a speaker's instructions? A trained navigator walks them instead of the human ones.

  .venv/bin/python bench/speaker_followability.py --navigator artifacts/runs/cmt_small_dagger/best \
      --speaker cms=artifacts/runs/cmt_small_dagger/best:artifacts/runs/speaker_cms_dagger/speaker \
      --speaker raw=artifacts/runs/cmt_small_dagger/best:artifacts/runs/speaker_raw/speaker

Each --speaker NAME=CMT:SPEAKER labels every path of --split with `crossmap describe --all`; the
navigator is then scored (`crossmap eval --checkpoint`) on the human split and on each labeled
copy, in a linked world under --work (symlinks to the world's files: nothing is copied; the
navigator's result on the human split is reused from --work when it is there). Text
metrics say how close the words are to a human's; this says whether they still lead to the goal
(Speaker-Follower's view of a speaker). A second table gives, per speaker, the rooms-on-path
fraction and the share of identical outputs (eval/speaker_quality.py), with the human
instructions' figures as the reference. Prints markdown tables; the JSON files stay in --work.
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
QUALITY = ("rooms_on_path", "identical_fraction", "room_mentions_per_instruction", "SPICE_approx_100", "BLEU-4")


def crossmap(*args: str) -> None:
    exe = shutil.which("crossmap") or str(Path(sys.executable).with_name("crossmap"))
    subprocess.run([exe, *args], check=True, cwd=REPO, stdout=subprocess.DEVNULL)


def quality(world: Path, split: str, labeled: Path | None) -> dict[str, float]:
    """Rooms on path, identical outputs and text metrics of a labeled split (None: the humans' first
    instruction of each path, scored against the path's other instructions)."""
    from crossmap_ros.eval.speaker_quality import speaker_text_report
    from crossmap_ros.world.procedural.rooms import node_room_types
    from crossmap_ros.world.r2r import Episode, load_r2r

    episodes = load_r2r(world / "r2r" / f"R2R_{split}.json")
    texts = [ep.instructions[0] for ep in (load_r2r(labeled) if labeled else episodes)]
    if labeled is None:
        episodes = [Episode(ep.path_id, ep.scan, ep.path, ep.heading, ep.distance, ep.instructions[1:])
                    for ep in episodes]
    report = speaker_text_report(episodes, texts, node_room_types(world))
    return {**report.get("rooms", {}), **report["identical"], **report["text"]}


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
    parser.add_argument("--no-repeat-ngram", help="describe's n-gram blocking (default: describe's)")
    parser.add_argument("--length-penalty", help="describe's length penalty (default: describe's)")
    parser.add_argument("--work", type=Path, default=REPO / "artifacts" / "followability")
    args = parser.parse_args()
    from crossmap_ros.world.robustness import linked_world

    world = linked_world(args.world, args.work / "world")
    rows = {"human": score(args.navigator, world, args.split, args.work, reuse=True)}
    texts = {"human": quality(world, args.split, None)}
    decoding = [item for flag, value in (("--no-repeat-ngram", args.no_repeat_ngram),
                                         ("--length-penalty", args.length_penalty)) if value is not None
                for item in (flag, value)]
    for spec in args.speaker:
        name, _, checkpoints = spec.partition("=")
        cmt, _, speaker = checkpoints.partition(":")
        if not (name and cmt and speaker):
            raise SystemExit(f"--speaker {spec!r}: expected NAME=CMT_DIR:SPEAKER_DIR")
        split = f"{args.split}_{name}"
        labeled = world / "r2r" / f"R2R_{split}.json"
        crossmap("describe", "--checkpoint", cmt, "--speaker", speaker, "--world", str(world), "--split",
                 args.split, "--all", "--out", str(labeled), "--beam", args.beam, *decoding)
        (world / "r2r" / f"scans_{split}.txt").write_text((args.world / "r2r" / f"scans_{args.split}.txt").read_text())
        rows[name] = score(args.navigator, world, split, args.work)
        texts[name] = quality(world, args.split, labeled)
    print(f"navigator {args.navigator}, {args.split}, speaker beam {args.beam}\n")
    print("| instructions | " + " | ".join(METRICS) + " |")
    print("|---|" + "---|" * len(METRICS))
    for name, metrics in rows.items():
        print(f"| {name} | " + " | ".join(f"{metrics[m]:.3f}" if m != "count" else str(metrics[m]) for m in METRICS) + " |")
    print("\n| instructions | " + " | ".join(QUALITY) + " |")
    print("|---|" + "---|" * len(QUALITY))
    for name, metrics in texts.items():
        print(f"| {name} | " + " | ".join(f"{metrics.get(m, float('nan')):.3f}" for m in QUALITY) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
