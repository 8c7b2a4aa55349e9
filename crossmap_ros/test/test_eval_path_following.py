"""Path following: how many reference moves an agent made, how it left the path, and whether its
route length follows the reference's."""

from __future__ import annotations

import math

import pytest

from crossmap_ros.eval.path_following import outcome, path_following
from crossmap_ros.eval.trajectories import TrajectoryError, index_instructions
from crossmap_ros.world.r2r import Episode


def episode(path_id: int, path: str) -> Episode:
    return Episode(path_id, "scan", list(path), 0.0, 1.0, ["go"])


@pytest.mark.parametrize(("reference", "agent", "want"), [
    ("abcd", "abcd", "exact"),
    ("abcd", "aabbcdd", "exact"),  # turns in place are not moves
    ("abcd", "abcde", "overshoot"),
    ("abcd", "ab", "stop_early"),
    ("abcd", "a", "stop_early"),
    ("abcd", "abx", "wrong_move"),
    ("abcd", "abxcd", "wrong_move"),  # back on the path later still left it at move 2
])
def test_outcome(reference: str, agent: str, want: str) -> None:
    assert outcome(list(reference), list(agent)) == want


def test_summary_counts_steps_and_lengths() -> None:
    episodes = [episode(1, "abc"), episode(2, "abcd"), episode(3, "abcde")]
    by_instr = index_instructions(episodes)
    # path 1: exact (2 moves of 2); path 2: stops after 1 move (of 3); path 3: wrong at move 3.
    summary = path_following({"1_0": list("abc"), "2_0": list("ab"), "3_0": list("abcxy")}, by_instr)
    assert summary.outcomes == {"exact": 1, "overshoot": 0, "stop_early": 1, "wrong_move": 1}
    assert summary.prefix_agreement == {1: 1.0, 2: 2 / 3, 3: 0.0, 4: 0.0}
    # move 2: made by paths 1 and 3 of the three on the path; move 3: path 3 was on it and left.
    assert summary.step_accuracy == {1: 1.0, 2: 2 / 3, 3: 0.0}
    assert summary.stopped_on_path == {1: 0, 2: 1, 3: 0, 4: 0}
    assert summary.moves_by_reference_length == {2: 2.0, 3: 1.0, 4: 4.0}
    assert math.isclose(summary.mean_moves, 7 / 3)
    assert math.isclose(summary.length_slope, 1.0)
    assert math.isclose(summary.length_correlation, 0.6546536707, rel_tol=1e-6)
    as_json = summary.to_json()  # --json carries every column the table prints
    assert as_json["stopped_on_path"] == summary.stopped_on_path and as_json["mean_moves"] == summary.mean_moves
    assert as_json["length_correlation"] == summary.length_correlation


def test_length_slope_is_one_for_a_perfect_follower_and_zero_for_a_fixed_length() -> None:
    episodes = [episode(1, "ab"), episode(2, "abc"), episode(3, "abcd")]
    by_instr = index_instructions(episodes)
    perfect = path_following({f"{e.path_id}_0": e.path for e in episodes}, by_instr)
    fixed = path_following({"1_0": list("abx"), "2_0": list("abx"), "3_0": list("abx")}, by_instr)
    assert math.isclose(perfect.length_slope, 1.0) and math.isclose(perfect.length_correlation, 1.0)
    assert math.isclose(fixed.length_slope, 0.0, abs_tol=1e-9) and math.isnan(fixed.length_correlation)


def test_unknown_instruction_and_empty_input_are_named() -> None:
    by_instr = index_instructions([episode(1, "ab")])
    with pytest.raises(TrajectoryError, match="9_0: unknown instr_id"):
        path_following({"9_0": ["a"]}, by_instr)
    with pytest.raises(TrajectoryError, match="no trajectories"):
        path_following({}, by_instr)
