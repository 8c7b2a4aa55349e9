"""Markdown result rows from run folders, so docs/RESULTS.md is generated, not hand-copied.

  python -m crossmap_ros.train.report artifacts/runs/cmt_small artifacts/runs/seq2seq_small ...
  python -m crossmap_ros.train.report RUNS --at-minutes 10 30 55   # same-time comparison
  python -m crossmap_ros.train.report RUNS --at-updates 500 1000   # same-updates comparison

The `--at-*` tables read each run's periodic evaluation (eval.csv, the fixed subset) and show
the val_unseen SR of the last evaluation at or before each mark, so runs of different speeds
compare at equal training time or equal updates.
"""

from __future__ import annotations

import argparse
import csv
import json
from collections.abc import Sequence
from pathlib import Path

HEADER = ("| run | model | ablation | split | SR | NE | SPL | OSR | nDTW | best / total updates "
          "| train time | episodes/s |\n|---|---|---|---|---|---|---|---|---|---|---|---|")


def _episodes_per_s(summary: dict) -> float:
    """Training episodes seen per second of training time, over the whole run."""
    return summary["updates"] * summary["batch_size"] * summary["world_size"] / max(summary["train_seconds"], 1e-9)


def rows(run: Path) -> list[str]:
    """One row per validation split of a finished run (results.json)."""
    summary = json.loads((run / "results.json").read_text())
    out = []
    for split, m in summary["splits"].items():
        out.append(
            f"| {run.name} | {summary['model']} | {summary['ablation']} | {split} | {m['SR']:.3f} | "
            f"{m['NE']:.2f} | {m['SPL']:.3f} | {m['OSR']:.3f} | {m['nDTW']:.3f} | "
            f"{summary['best_update']} / {summary['updates']} | {summary['train_seconds'] / 60:.1f} min | "
            f"{_episodes_per_s(summary):.1f} |"
        )
    return out


def curve_at(run: Path, marks: Sequence[float], key: str, split: str = "val_unseen") -> list[str]:
    """SR of the last periodic evaluation with `key` (update or minutes) <= each mark.

    '-' where the run has no evaluation that early, or ended before the mark."""
    with (run / "eval.csv").open(newline="") as f:
        evals = [r for r in csv.DictReader(f) if r["split"] == split]

    def position(row: dict[str, str]) -> float:
        return float(row["train_seconds"]) / 60 if key == "minutes" else int(row["update"])

    out = []
    for mark in marks:
        seen = [r for r in evals if position(r) <= mark]
        reached = bool(evals) and position(evals[-1]) >= mark
        out.append(f"{float(seen[-1]['SR']):.3f} (u{seen[-1]['update']})" if seen and reached else "-")
    return out


def curve_table(runs: Sequence[Path], marks: Sequence[float], key: str) -> str:
    unit = "min" if key == "minutes" else "updates"
    lines = ["| run | " + " | ".join(f"{m:g} {unit}" for m in marks) + " |",
             "|---|" + "---|" * len(marks)]
    lines += [f"| {run.name} | " + " | ".join(curve_at(run, marks, key)) + " |" for run in runs]
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m crossmap_ros.train.report", description=__doc__)
    parser.add_argument("runs", nargs="+", type=Path, help="run folders with results.json")
    marks = parser.add_mutually_exclusive_group()
    marks.add_argument("--at-minutes", type=float, nargs="+", help="val_unseen SR (eval subset) at these training minutes")
    marks.add_argument("--at-updates", type=int, nargs="+", help="val_unseen SR (eval subset) at these updates")
    args = parser.parse_args(argv)
    if args.at_minutes or args.at_updates:
        print(curve_table(args.runs, args.at_minutes or args.at_updates, "minutes" if args.at_minutes else "updates"))
        return 0
    print(HEADER)
    for run in args.runs:
        print("\n".join(rows(run)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
