"""Which room type each viewpoint of a procedural world lies in, read from houses/<scan>.json.

The speaker metrics need it to tell whether a room an instruction names is one the path visits.
Only procedural worlds have houses/; real Matterport worlds give an empty mapping.
"""

from __future__ import annotations

import json
from pathlib import Path


def node_room_types(world_dir: str | Path) -> dict[str, dict[str, str]]:
    """{scan: {viewpoint id: room type}} for every house record of the world ({} if none)."""
    out: dict[str, dict[str, str]] = {}
    for path in sorted((Path(world_dir) / "houses").glob("*.json")):
        record = json.loads(path.read_text())
        types = {room["id"]: room["type"] for room in record["rooms"]}
        out[record["scan"]] = {vp["image_id"]: types[vp["room"]] for vp in record["viewpoints"]}
    return out
