"""Markdown result rows from run folders, so docs/RESULTS.md is generated, not hand-copied.

  python -m crossmap_ros.train.report artifacts/runs/cmt_small artifacts/runs/seq2seq_small ...
"""

from __future__ import annotations

import argparse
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


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m crossmap_ros.train.report", description=__doc__)
    parser.add_argument("runs", nargs="+", type=Path, help="run folders with results.json")
    args = parser.parse_args(argv)
    print(HEADER)
    for run in args.runs:
        print("\n".join(rows(run)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
