"""Can a person walk a description? Two checks of a speaker's text against its path.

first move: the first direction the text names (left, right, straight, around) against the first
  edge's heading relative to the start heading, classed as the instruction generator names turns
  (world/procedural/instructions.turn_word: under 35 degrees straight, from 140 around, else the
  side; a slight turn counts as its side). A text that names no direction before it ends counts
  as not agreeing, and is counted apart.
complete: the text ends as a sentence ends (., ! or ?), so it was neither cut by the decoder's
  length limit nor stopped mid-phrase ("... stop next to").
The same checks of the human instructions give the ceiling to compare with.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

from crossmap_ros.eval.text_metrics import tokenize
from crossmap_ros.world.procedural.instructions import turn_word

_DIRECTION_WORDS = {"left": "left", "right": "right", "straight": "straight", "forward": "straight",
                    "ahead": "straight", "around": "around"}


def path_first_move(graph: Any, path: Sequence[str], heading: float) -> str | None:
    """left, right, straight or around for the path's first edge from `heading` (R2R convention:
    radians clockwise from north); None for a one-node path."""
    if len(path) < 2:
        return None
    edge_heading = graph.relative(path[0], path[1])[0]
    turn = math.degrees(math.remainder(edge_heading - heading, 2 * math.pi))
    return turn_word(turn).split()[-1]  # "slight left" is a left


def text_first_move(text: str) -> str | None:
    """The first direction a text names ("u-turn" and "turn back" are around), or None."""
    tokens = tokenize(text).split()
    for i, token in enumerate(tokens):
        if token == "u" and i + 1 < len(tokens) and tokens[i + 1] == "turn":
            return "around"
        if token == "back" and i > 0 and tokens[i - 1] == "turn":
            return "around"
        if token in _DIRECTION_WORDS:
            return _DIRECTION_WORDS[token]
    return None


def is_complete(text: str) -> bool:
    return text.rstrip().endswith((".", "!", "?"))


def walkable_report(world: Any, episodes: Sequence[Any], texts: Sequence[str]) -> dict[str, float]:
    """First-move agreement, texts naming no direction, and complete texts, as fractions of the
    paths of more than one node (first move) and of all texts (complete)."""
    if len(episodes) != len(texts):
        raise ValueError(f"{len(episodes)} episodes but {len(texts)} texts")
    moves = [(path_first_move(world.graphs[ep.scan], ep.path, ep.heading), text_first_move(text))
             for ep, text in zip(episodes, texts)]
    moves = [(want, said) for want, said in moves if want is not None]
    count = max(len(moves), 1)
    return {"first_move_agrees": sum(want == said for want, said in moves) / count,
            "first_move_unnamed": sum(said is None for _, said in moves) / count,
            "complete": sum(is_complete(text) for text in texts) / max(len(texts), 1),
            "count": len(texts)}
