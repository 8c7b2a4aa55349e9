"""R2R submission trajectories: reading the file format and checking each trajectory.

The format is the R2R leaderboard's: `[{"instr_id": "<path_id>_<k>", "trajectory": [[viewpoint,
heading, elevation], ...]}, ...]`, where k indexes the episode's instructions. A trajectory must start
at the episode's start and move only along graph edges; staying on a viewpoint (a turn in place) is
allowed, as in the reference evaluator. Every problem raises `TrajectoryError` naming the instr_id.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from pathlib import Path

from crossmap_ros.world.graph import NavGraph
from crossmap_ros.world.r2r import Episode, expand_instructions


class TrajectoryError(ValueError):
    """A submission entry that cannot be scored; the message names its instr_id."""


def index_instructions(episodes: Sequence[Episode]) -> dict[str, Episode]:
    """Map every instruction id ("<path_id>_<k>") of the episodes to its episode."""
    return {item.instr_id: item.episode for item in expand_instructions(episodes)}


def parse_submission(entries: object) -> dict[str, list[str]]:
    """Viewpoint lists by instr_id from decoded submission JSON, in file order."""
    if not isinstance(entries, list):
        raise TrajectoryError("a trajectory file must hold a JSON list of entries")
    trajectories: dict[str, list[str]] = {}
    for position, entry in enumerate(entries):
        if not isinstance(entry, dict) or not isinstance(entry.get("instr_id"), str):
            raise TrajectoryError(f"entry {position} has no string instr_id")
        instr_id = entry["instr_id"]
        if instr_id in trajectories:
            raise TrajectoryError(f"{instr_id}: appears more than once")
        trajectories[instr_id] = _viewpoints(instr_id, entry.get("trajectory"))
    return trajectories


def _viewpoints(instr_id: str, steps: object) -> list[str]:
    """The viewpoint of each [viewpoint, heading, elevation] step."""
    if not isinstance(steps, list) or not steps:
        raise TrajectoryError(f"{instr_id}: empty or missing trajectory")
    viewpoints = []
    for step in steps:
        if not isinstance(step, (list, tuple)) or not step or not isinstance(step[0], str):
            raise TrajectoryError(f"{instr_id}: step {step!r} is not [viewpoint, heading, elevation]")
        viewpoints.append(step[0])
    return viewpoints


def load_submission(path: str | Path) -> dict[str, list[str]]:
    """Read a trajectory file in the R2R submission format."""
    with open(path, encoding="utf-8") as handle:
        return parse_submission(json.load(handle))


def validate_trajectory(instr_id: str, trajectory: Sequence[str],
                        by_instr: Mapping[str, Episode],
                        graphs: Mapping[str, NavGraph]) -> Episode:
    """Check one trajectory against its episode and graph; return the episode."""
    episode = by_instr.get(instr_id)
    if episode is None:
        raise TrajectoryError(f"{instr_id}: unknown instr_id for this split")
    if not trajectory:
        raise TrajectoryError(f"{instr_id}: empty trajectory")
    if trajectory[0] != episode.path[0]:
        raise TrajectoryError(
            f"{instr_id}: starts at {trajectory[0]}, not at the episode start {episode.path[0]}")
    graph = graphs[episode.scan]
    for a, b in zip(trajectory[:-1], trajectory[1:]):
        if a != b and not graph.has_edge(a, b):
            raise TrajectoryError(f"{instr_id}: step {a} -> {b} is not an edge of scan {episode.scan}")
    return episode
