"""Room-to-Room (R2R) episode files: read, validate against graphs, write, expand to instructions.

An R2R file is a JSON list of objects with `path_id`, `scan`, `path` (viewpoint ids), `heading`
(radians, the agent's start heading), `distance` (metres, the path length) and `instructions`
(list of strings; empty for unlabeled augmentation paths). Other keys are kept in
`Episode.extras` and written back unchanged.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from crossmap_ros.outputs import write_text_atomic
from crossmap_ros.world.graph import NavGraph

REQUIRED = ("path_id", "scan", "path", "heading", "distance", "instructions")


class R2RFormatError(ValueError):
    """An R2R file or episode is invalid; the message names the file, path_id and problem."""


@dataclass
class Episode:
    """One R2R path with its instructions."""

    path_id: int | str
    scan: str
    path: list[str]
    heading: float
    distance: float
    instructions: list[str]
    extras: dict[str, Any] = field(default_factory=dict)

    def with_instructions(self, instructions: list[str]) -> Episode:
        """This path with other instructions (extras dropped: they belonged to the old ones)."""
        return Episode(self.path_id, self.scan, list(self.path), self.heading, self.distance, instructions)

    def to_json(self) -> dict[str, Any]:
        """The R2R JSON object of this episode (extras included)."""
        return {
            "distance": self.distance,
            "scan": self.scan,
            "path_id": self.path_id,
            "path": list(self.path),
            "heading": self.heading,
            "instructions": list(self.instructions),
            **self.extras,
        }


@dataclass(frozen=True)
class InstructionItem:
    """One (episode, instruction) pair, the unit R2R agents train and are evaluated on."""

    instr_id: str
    episode: Episode
    instruction: str


def _episode(item: Any, index: int, source: str) -> Episode:
    """Parse one JSON object, checking types; errors name the file and path_id."""
    if not isinstance(item, dict):
        raise R2RFormatError(f"{source}: item {index}: expected an object, got {type(item).__name__}")
    where = f"{source}: path_id {item.get('path_id', f'? (item {index})')}"
    missing = [k for k in REQUIRED if k not in item]
    if missing:
        raise R2RFormatError(f"{where}: missing field(s) {missing}")
    path_id = item["path_id"]
    if isinstance(path_id, bool) or not isinstance(path_id, (int, str)):
        raise R2RFormatError(f"{where}: 'path_id' must be an integer or string")
    if not isinstance(item["scan"], str) or not item["scan"]:
        raise R2RFormatError(f"{where}: 'scan' must be a non-empty string")
    path = item["path"]
    if not isinstance(path, list) or not path or not all(isinstance(v, str) for v in path):
        raise R2RFormatError(f"{where}: 'path' must be a non-empty list of viewpoint ids")
    numbers = {}
    for key in ("heading", "distance"):
        value = item[key]
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise R2RFormatError(f"{where}: '{key}' must be a finite number, got {value!r}")
        numbers[key] = float(value)
    instructions = item["instructions"]
    if not isinstance(instructions, list) or not all(isinstance(s, str) for s in instructions):
        raise R2RFormatError(f"{where}: 'instructions' must be a list of strings")
    extras = {k: v for k, v in item.items() if k not in REQUIRED}
    return Episode(path_id, item["scan"], list(path), numbers["heading"], numbers["distance"], list(instructions), extras)


def parse_r2r(data: Any, source: str = "<memory>") -> list[Episode]:
    """Episodes from decoded R2R JSON; path_ids must be unique."""
    if not isinstance(data, list):
        raise R2RFormatError(f"{source}: expected a JSON list of episodes")
    episodes = [_episode(item, i, source) for i, item in enumerate(data)]
    seen: set[int | str] = set()
    for ep in episodes:
        if ep.path_id in seen:
            raise R2RFormatError(f"{source}: path_id {ep.path_id}: duplicate path_id")
        seen.add(ep.path_id)
    return episodes


def validate(
    episodes: Iterable[Episode],
    graphs: Mapping[str, NavGraph],
    source: str = "<memory>",
    distance_tolerance: float | None = None,
) -> None:
    """Check scans, viewpoints and that every step is an edge (and, optionally, `distance`)."""
    for ep in episodes:
        where = f"{source}: path_id {ep.path_id}"
        graph = graphs.get(ep.scan)
        if graph is None:
            raise R2RFormatError(f"{where}: unknown scan {ep.scan}")
        for vp in ep.path:
            if vp not in graph:
                raise R2RFormatError(f"{where}: viewpoint {vp} is not in scan {ep.scan}")
        for step, (a, b) in enumerate(zip(ep.path[:-1], ep.path[1:])):
            if not graph.has_edge(a, b):
                raise R2RFormatError(f"{where}: step {step} {a} -> {b} is not an edge of scan {ep.scan}")
        if distance_tolerance is not None:
            length = graph.path_length(ep.path)
            if abs(length - ep.distance) > distance_tolerance:
                raise R2RFormatError(
                    f"{where}: distance {ep.distance:.3f} differs from the path length {length:.3f} "
                    f"by more than {distance_tolerance} m"
                )


def load_r2r(
    path: str | Path,
    graphs: Mapping[str, NavGraph] | None = None,
    distance_tolerance: float | None = None,
) -> list[Episode]:
    """Read an R2R JSON file; with `graphs`, also validate every episode against them."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"R2R file not found: {path}")
    try:
        data = json.loads(path.read_text())
    except json.JSONDecodeError as error:
        raise R2RFormatError(f"{path}: not valid JSON ({error})") from None
    episodes = parse_r2r(data, str(path))
    if graphs is not None:
        validate(episodes, graphs, str(path), distance_tolerance)
    return episodes


def save_r2r(path: str | Path, episodes: Iterable[Episode]) -> None:
    """Write episodes as an R2R JSON file (extras written back as top-level keys), atomically."""
    write_text_atomic(path, json.dumps([ep.to_json() for ep in episodes], indent=1))


def expand_instructions(episodes: Sequence[Episode]) -> list[InstructionItem]:
    """One item per instruction, `instr_id = "<path_id>_<k>"` as the R2R evaluators expect."""
    return [
        InstructionItem(f"{ep.path_id}_{k}", ep, text)
        for ep in episodes
        for k, text in enumerate(ep.instructions)
    ]
