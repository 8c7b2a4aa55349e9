"""Navigation metrics: hand-computed cases on a line, and the 1,500 reference conformance vectors."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from crossmap_ros.eval.nav_metrics import METRIC_KEYS, aggregate, drop_repeats, score_episode
from crossmap_ros.world.graph import load_scans

# Viewpoints on a line, x in metres: A=0, B=2, C=4, D=6; shortest-path distance is |dx|.
X = {"A": 0.0, "B": 2.0, "C": 4.0, "D": 6.0}
REFERENCE = ["A", "B", "C", "D"]


def line_distance(a: str, b: str) -> float:
    return abs(X[a] - X[b])


def test_perfect_trajectory_scores_one() -> None:
    s = score_episode(line_distance, REFERENCE, REFERENCE)
    assert (s.SR, s.OSR, s.SPL, s.nDTW, s.SDTW, s.CLS) == (1.0,) * 6
    assert (s.TL, s.NE, s.OE) == (6.0, 0.0, 0.0)


def test_short_trajectory_by_hand() -> None:
    s = score_episode(line_distance, ["A", "B"], REFERENCE)
    assert (s.TL, s.NE, s.OE, s.SR, s.OSR, s.SPL, s.SDTW) == (2.0, 4.0, 4.0, 0.0, 0.0, 0.0, 0.0)
    # DTW of [A, B] against [A, B, C, D]: 0 + 0 + 2 + 4 = 6, normalised by 3 m * 4 nodes.
    assert s.nDTW == pytest.approx(math.exp(-6 / 12))
    coverage = (1 + 1 + math.exp(-2 / 3) + math.exp(-4 / 3)) / 4
    expected = coverage * 6
    assert s.CLS == pytest.approx(coverage * expected / (expected + abs(expected - 2)))


def test_overshoot_and_back_succeeds_with_spl_penalty() -> None:
    s = score_episode(line_distance, ["A", "B", "C", "D", "C"], REFERENCE)
    assert (s.TL, s.NE, s.OE, s.SR, s.OSR) == (8.0, 2.0, 0.0, 1.0, 1.0)
    assert s.SPL == pytest.approx(6 / 8)


def test_stopping_short_inside_the_radius_caps_spl_at_one() -> None:
    """TL 4 m < the 6 m ideal: SPL = SR * ideal / max(TL, ideal) = 1, not 6/4 (the ideal length
    is in the denominator's max, as in the reference evaluator)."""
    s = score_episode(line_distance, ["A", "B", "C"], REFERENCE)
    assert (s.TL, s.NE, s.SR) == (4.0, 2.0, 1.0)
    assert s.SPL == 1.0


def test_success_threshold_is_strict() -> None:
    x3 = {**X, "E": 3.0}
    s = score_episode(lambda a, b: abs(x3[a] - x3[b]), ["A", "B", "E"], ["A", "B", "E", "D"])
    assert (s.NE, s.SR) == (3.0, 0.0)


def test_repeated_viewpoints_change_nothing() -> None:
    assert drop_repeats(["A", "A", "B", "B", "A"]) == ["A", "B", "A"]
    plain = score_episode(line_distance, ["A", "B", "C"], REFERENCE)
    assert score_episode(line_distance, ["A", "A", "B", "B", "B", "C"], REFERENCE) == plain


def test_aggregate_is_the_mean_with_count() -> None:
    scores = [score_episode(line_distance, t, REFERENCE) for t in (REFERENCE, ["A", "B"])]
    summary = aggregate(scores)
    assert summary["count"] == 2
    assert summary["SR"] == 0.5 and summary["TL"] == 4.0
    assert list(summary) == [*METRIC_KEYS, "count"]


def test_empty_input_is_rejected() -> None:
    with pytest.raises(ValueError):
        score_episode(line_distance, [], REFERENCE)
    with pytest.raises(ValueError):
        aggregate([])


def test_every_conformance_record_matches(shared_data: Path) -> None:
    vectors = json.loads((shared_data / "conformance" / "r2r_metric_vectors.json").read_text())
    records = vectors["records"]
    graphs = load_scans(shared_data / "matterport" / "connectivity", {r["scan"] for r in records})
    worst = 0.0
    for record in records:
        graph = graphs[record["scan"]]
        got = score_episode(graph.distance, record["trajectory"], record["reference"]).as_dict()
        errors = {k: abs(got[k] - record["metrics"][k]) for k in METRIC_KEYS}
        assert max(errors.values()) <= 1e-6, (record["path_id"], record["agent"], errors)
        worst = max(worst, *errors.values())
    assert len(records) == vectors["n"] == 1500
    print(f"{len(records)} conformance records match; max abs error {worst:.3g}")
