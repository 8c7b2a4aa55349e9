"""Where along the reference path an agent goes wrong: per-step agreement and stopping (issue 13).

SR and nDTW say how far an agent ends from the goal, not when it left the reference path or whether
its route length follows the instruction's. This reads trajectories in the R2R submission format
and reports, per instruction, how many reference moves the agent followed before its first
departure, and how that departure happened:

  exact       every reference move, then STOP at the goal;
  overshoot   every reference move, then further moves;
  stop_early  a prefix of the reference moves, then STOP;
  wrong_move  a prefix, then a move to another node.

`moves_by_reference_length` and `length_slope` (least squares of the agent's moves on the
reference's) show whether route length follows the instruction: 1 is a perfect follower, 0 an agent
whose length ignores the instruction. `length_correlation` (Pearson) separates the two ways a slope
is low: routes that do not vary with the reference, or routes that vary at random. `stopped_on_path`
counts, per reference move j, the agents that were on the path and stopped there although the
reference goes on (what `stop_early` is made of). Turns in place (repeated viewpoints) are not moves.
"""

from __future__ import annotations

from collections import Counter, defaultdict
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass

import numpy as np

from crossmap_ros.eval.trajectories import TrajectoryError
from crossmap_ros.world.r2r import Episode

OUTCOMES = ("exact", "overshoot", "stop_early", "wrong_move")


def moves(trajectory: Sequence[str]) -> list[str]:
    """The visited nodes with turns in place removed (start included)."""
    nodes = list(trajectory[:1])
    for node in trajectory[1:]:
        if node != nodes[-1]:
            nodes.append(node)
    return nodes


def followed_moves(reference: Sequence[str], nodes: Sequence[str]) -> int:
    """How many of the reference's moves the agent made, in order, before its first departure."""
    k = 0
    while k + 1 < len(reference) and k + 1 < len(nodes) and nodes[k + 1] == reference[k + 1]:
        k += 1
    return k


def outcome(reference: Sequence[str], trajectory: Sequence[str]) -> str:
    """One of OUTCOMES for an agent's trajectory against the reference path."""
    nodes = moves(trajectory)
    return _outcome(reference, nodes, followed_moves(reference, nodes))


def _outcome(reference: Sequence[str], nodes: Sequence[str], k: int) -> str:
    """outcome() from the agent's moves and the count of reference moves it followed."""
    if k == len(reference) - 1:
        return "exact" if len(nodes) == len(reference) else "overshoot"
    return "stop_early" if len(nodes) == k + 1 else "wrong_move"


@dataclass
class PathFollowing:
    """The summary over a set of instructions (see the module docstring)."""

    instructions: int
    outcomes: dict[str, int]
    prefix_agreement: dict[int, float]
    """j -> share of instructions whose reference has >= j moves and whose agent made the first j."""
    step_accuracy: dict[int, float]
    """j -> share that made reference move j, of those that made moves 1..j-1 (references >= j)."""
    stopped_on_path: dict[int, int]
    """j -> agents that made moves 1..j-1 and stopped instead of making move j."""
    moves_by_reference_length: dict[int, float]
    mean_moves: float
    length_slope: float
    length_correlation: float

    def to_json(self) -> dict[str, object]:
        return asdict(self)


def path_following(trajectories: Mapping[str, Sequence[str]],
                   by_instr: Mapping[str, Episode]) -> PathFollowing:
    """Summarise trajectories (viewpoints by instr_id) against their episodes' reference paths."""
    if not trajectories:
        raise TrajectoryError("no trajectories to summarise")
    outcomes: Counter[str] = Counter({name: 0 for name in OUTCOMES})
    eligible: Counter[int] = Counter()  # j -> instructions whose reference has >= j moves
    on_path: Counter[int] = Counter()  # j -> of those, the ones that made moves 1..j-1
    reached: Counter[int] = Counter()  # j -> of those, the ones that made moves 1..j
    stopped: Counter[int] = Counter()
    lengths: dict[int, list[int]] = defaultdict(list)
    for instr_id, trajectory in trajectories.items():
        episode = by_instr.get(instr_id)
        if episode is None:
            raise TrajectoryError(f"{instr_id}: unknown instr_id for this split")
        reference, nodes = episode.path, moves(trajectory)
        k = followed_moves(reference, nodes)
        outcomes[_outcome(reference, nodes, k)] += 1
        for j in range(1, len(reference)):
            eligible[j] += 1
            on_path[j] += k >= j - 1
            reached[j] += k >= j
        if k < len(reference) - 1 and len(nodes) == k + 1:
            stopped[k + 1] += 1
        lengths[len(reference) - 1].append(len(nodes) - 1)
    prefix = {j: reached[j] / eligible[j] for j in sorted(eligible)}
    step = {j: reached[j] / on_path[j] for j in sorted(eligible) if on_path[j]}
    ref = np.concatenate([np.full(len(v), k) for k, v in lengths.items()])
    agent = np.concatenate([np.asarray(v) for v in lengths.values()])
    varied = len(set(ref.tolist())) > 1
    slope = float(np.polyfit(ref, agent, 1)[0]) if varied else float("nan")
    correlation = float(np.corrcoef(ref, agent)[0, 1]) if varied and agent.std() > 0 else float("nan")
    return PathFollowing(
        len(trajectories), dict(outcomes), prefix, step,
        {j: stopped[j] for j in sorted(eligible)},
        {k: float(np.mean(v)) for k, v in sorted(lengths.items())}, float(agent.mean()), slope, correlation,
    )

