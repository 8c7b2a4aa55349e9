"""R2R submission parsing: viewpoints extracted in order, malformed entries rejected by instr_id."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from crossmap_ros.eval.trajectories import TrajectoryError, load_submission, parse_submission


def test_viewpoints_in_file_order(tmp_path: Path) -> None:
    path = tmp_path / "sub.json"
    path.write_text(json.dumps([
        {"instr_id": "3_1", "trajectory": [["a", 0.0, 0.0], ["b", 1.5, -0.5]]},
        {"instr_id": "2_0", "trajectory": [["c", 0.0, 0.0]]},
    ]))
    assert load_submission(path) == {"3_1": ["a", "b"], "2_0": ["c"]}


@pytest.mark.parametrize(("entries", "message"), [
    ({"instr_id": "1_0"}, "JSON list"),
    ([{"trajectory": [["a", 0, 0]]}], "entry 0 has no string instr_id"),
    ([{"instr_id": "1_0"}], "1_0: empty or missing trajectory"),
    ([{"instr_id": "1_0", "trajectory": [[]]}], "1_0: step"),
    ([{"instr_id": "1_0", "trajectory": ["a"]}], "1_0: step"),
])
def test_malformed_entries(entries: object, message: str) -> None:
    with pytest.raises(TrajectoryError, match=message):
        parse_submission(entries)
