"""Scores of a navigator on a split and on its rewritten copies (world/robustness.py): the SR drops.

Kept out of world/ because it rolls out a torch policy.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from crossmap_ros.world.spoken import REWRITES


def score_robustness(world_dir: Path, checkpoint: Path, split: str = "val_unseen", device: str = "cpu") -> dict[str, Any]:
    """Aggregate metrics of `checkpoint` on `split` and its rewritten copies in the linked world."""
    from crossmap_ros.eval.rollouts.scoring import NavigatorScorer
    from crossmap_ros.world.world import World

    world = World.load(world_dir)
    scorer = NavigatorScorer(world, checkpoint, device)
    names = (split, *(f"{split}_{kind}" for kind in REWRITES))
    rows = {name: scorer.score(world.split(name)) for name in names}
    base = rows[split]["SR"]
    return {"checkpoint": str(checkpoint), "split": split, "metrics": rows,
            "sr_drop": {name: base - m["SR"] for name, m in rows.items() if name != split}}


def robustness_table(report: dict[str, Any]) -> str:
    """Markdown table of a `score_robustness` report."""
    lines = ["| instructions | SR | SPL | NE | SR drop |", "|---|---|---|---|---|"]
    for name, m in report["metrics"].items():
        drop = report["sr_drop"].get(name)
        lines.append(f"| {name} | {m['SR']:.3f} | {m['SPL']:.3f} | {m['NE']:.2f} | "
                     f"{'' if drop is None else f'{drop:+.3f}'} |")
    return "\n".join(lines)
