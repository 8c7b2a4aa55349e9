"""`draw_house`: a top-down plan of a generated house, one panel per floor, with a path on it.

`draw_floor` draws one floor's plan (rooms, walls, doors, objects) into given axes, for other pictures
(the demo's trajectories).
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.patches import Rectangle  # noqa: E402

from crossmap_ros.world.graph import load_connectivity  # noqa: E402

ROOM_COLOURS = {
    "kitchen": "#f6d6a8", "living room": "#cfe3b4", "bedroom": "#c9d7f0", "bathroom": "#b9e6e6",
    "hallway": "#eeeeee", "dining room": "#f3c6b5", "office": "#e2d1ef", "laundry room": "#d8eef7",
    "garage": "#d5d2cc", "closet": "#e8dfcf", "balcony": "#dff3d6", "porch": "#e7efd2",
    "family room": "#f5e6b8", "stairs": "#cfc6bd", "entryway": "#f1e4d6",
}
SHORT = {"laundry room": "laundry", "dining room": "dining", "living room": "living", "family room": "family"}


def draw_edges(ax: Any, graph: Any, floor_of: dict[str, int], floor: int, color: str, width: float) -> None:
    """The navigation graph's edges that touch `floor`, each once."""
    for a in graph.nodes:
        for b in graph.neighbors(a):
            if a < b and floor in (floor_of[a], floor_of[b]):
                pa, pb = graph.position(a), graph.position(b)
                ax.plot([pa[0], pb[0]], [pa[1], pb[1]], color=color, lw=width, zorder=3)


def draw_house(world_dir: str | Path, scan: str, out_png: str | Path, path: Sequence[str] | None = None) -> Path:
    """Draw rooms, walls, doors, objects, viewpoints, edges and an optional path to a PNG."""
    world_dir = Path(world_dir)
    record = json.loads((world_dir / "houses" / f"{scan}.json").read_text())
    graph = load_connectivity(world_dir / "connectivity" / f"{scan}_connectivity.json")
    floor_of = {v["image_id"]: v["floor"] for v in record["viewpoints"]}
    floors = record["floors"]
    fig, axes = plt.subplots(1, floors, figsize=(7.5 * floors, 7.0), squeeze=False)
    for f, ax in enumerate(axes[0]):
        draw_floor(ax, record, f)
        draw_edges(ax, graph, floor_of, f, color="#7a7a7a", width=0.7)
        pts = [graph.position(v) for v in graph.nodes if floor_of[v] == f]
        ax.scatter([p[0] for p in pts], [p[1] for p in pts], s=12, color="#333333", zorder=4)
        if path:
            on = [graph.position(v) for v in path if floor_of[v] == f or _touches(path, v, floor_of, f)]
            if on:
                ax.plot([p[0] for p in on], [p[1] for p in on], color="#d62728", lw=2.6, zorder=5)
                if floor_of[path[0]] == f:
                    ax.scatter(*graph.position(path[0])[:2], s=90, marker="o", color="#2ca02c", zorder=6, label="start")
                if floor_of[path[-1]] == f:
                    ax.scatter(*graph.position(path[-1])[:2], s=140, marker="*", color="#d62728", zorder=6, label="goal")
                ax.legend(loc="upper right", fontsize=8)
        ax.set_title(f"{scan}: floor {f}")
        ax.set_aspect("equal")
        ax.autoscale_view()
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
    fig.tight_layout()
    out = Path(out_png)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def _touches(path: Sequence[str], vp: str, floor_of: dict[str, int], f: int) -> bool:
    """A path viewpoint on another floor that is one step from this floor (stairs), so the line continues."""
    i = list(path).index(vp)
    return any(0 <= j < len(path) and floor_of[path[j]] == f for j in (i - 1, i + 1))


def draw_floor(ax: plt.Axes, record: dict, f: int) -> None:
    """Rooms (coloured, labelled), objects, walls (exterior thicker) and doors of one floor."""
    for room in record["rooms"]:
        if room["floor"] != f:
            continue
        x0, y0, x1, y1 = room["rect"]
        ax.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, facecolor=ROOM_COLOURS[room["type"]], edgecolor="#8c8276",
                               lw=0.0, hatch="--" if room["type"] == "stairs" else None, zorder=0))
        ax.text((x0 + x1) / 2, y1 - 0.25, SHORT.get(room["type"], room["type"]), ha="center", va="top",
                fontsize=8, fontweight="bold", color="#444444", zorder=7)
    for obj in record["objects"]:
        if obj["floor"] != f:
            continue
        (x, y, _), (w, d) = obj["position"], obj["size"]
        ax.add_patch(Rectangle((x - w / 2, y - d / 2), w, d, facecolor="#a0785a", alpha=0.55, edgecolor="#6b4f3a",
                               lw=0.5, zorder=1))
        ax.text(x, y, obj["category"], ha="center", va="center", fontsize=5, color="#3b2a1e", zorder=2)
    for wall in record["walls"]:
        if wall["floor"] == f:
            ax.plot([wall["a"][0], wall["b"][0]], [wall["a"][1], wall["b"][1]], color="black",
                    lw=2.6 if wall["exterior"] else 1.6, solid_capstyle="butt", zorder=2)
    for door in record["doors"]:
        if door["floor"] == f:
            ax.plot([door["a"][0], door["b"][0]], [door["a"][1], door["b"][1]], color="#1f77b4", lw=1.0,
                    ls=":", zorder=2)
