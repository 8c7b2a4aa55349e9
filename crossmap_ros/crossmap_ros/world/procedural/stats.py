"""Dataset statistics of any world (procedural or R2R) so the two can be compared side by side."""

from __future__ import annotations

import re
from collections.abc import Mapping

import numpy as np

from crossmap_ros.world.world import World

_WORD = re.compile(r"[a-z]+")


def world_statistics(world: World, splits: tuple[str, ...] = ("train", "val_seen", "val_unseen")) -> dict[str, float]:
    """Houses, graph size and spacing, path and instruction statistics of the labelled splits."""
    graphs = world.graphs.values()
    lengths = [g.edge_length(a, b) for g in graphs for a in g.nodes for b in g.neighbors(a) if a < b]
    nodes = [len(g) for g in graphs]
    episodes = [ep for name in splits if name in world.splits for ep in world.split(name)]
    texts = [t for ep in episodes for t in ep.instructions]
    train_words = {w for ep in world.splits.get("train", []) for t in ep.instructions for w in _WORD.findall(t.lower())}
    return {
        "houses": len(nodes),
        "viewpoints per house": float(np.mean(nodes)),
        "edges per viewpoint": 2.0 * len(lengths) / max(1, sum(nodes)),
        "edge length (m)": float(np.mean(lengths)),
        "paths": len(episodes),
        "viewpoints per path": float(np.mean([len(ep.path) for ep in episodes])),
        "path length (m)": float(np.mean([ep.distance for ep in episodes])),
        "instructions": len(texts),
        "words per instruction": float(np.mean([len(t.split()) for t in texts])),
        "vocabulary (train)": len(train_words),
    }


def format_table(columns: Mapping[str, Mapping[str, float]]) -> str:
    """A Markdown table with one column per world."""
    names = list(columns)
    rows = list(next(iter(columns.values())))
    out = ["| statistic | " + " | ".join(names) + " |", "| --- |" + " ---: |" * len(names)]
    for row in rows:
        cells = [_fmt(columns[n].get(row, float("nan"))) for n in names]
        out.append(f"| {row} | " + " | ".join(cells) + " |")
    return "\n".join(out)


def _fmt(value: float) -> str:
    return f"{value:,}" if isinstance(value, int) else f"{value:.2f}"
