"""Speaker metrics beyond n-gram overlap: are the rooms it names on the path, and does it repeat itself?

rooms on path: every room word of an instruction (longest phrase first, whole words, after
  `text_metrics.tokenize`) is mapped to its room type; a mention counts as on the path when some
  viewpoint of the path lies in a room of that type. The score is on-path mentions / all mentions
  over the corpus (micro average). Rooms named as landmarks off the path ("by the door to the
  bathroom") count as off the path, so the generator's own instructions score below 1: compare a
  speaker with the same figure for the human references.
identical outputs: the fraction of paths whose instruction is word for word (after `tokenize`)
  the instruction of at least one other path.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Mapping, Sequence
from typing import Any

from crossmap_ros.eval.text_metrics import text_scores, tokenize
from crossmap_ros.world.procedural.catalog import CATEGORIES
from crossmap_ros.world.procedural.instructions import OBJECT_WORDS, ROOM_WORDS
from crossmap_ros.world.spoken import AUGMENT, HELD_OUT


def _phrases(tables: Sequence[Mapping[str, Sequence[str]]]) -> dict[tuple[str, ...], str]:
    """Name as tokens -> what it names, over several {thing: names} tables."""
    return {tuple(tokenize(word).split()): thing for table in tables for thing, words in table.items() for word in words}


_ROOMS = _phrases((ROOM_WORDS, HELD_OUT.rooms, AUGMENT.rooms))
"""The templates' room names and the rewrites' (so a speaker that learned those is measured too)."""
_OBJECTS = _phrases(({c.name: (c.name,) for c in CATEGORIES}, OBJECT_WORDS))
"""Every object category of the generator by its own name and the templates' other names."""


def _mentions(text: str, phrases: Mapping[tuple[str, ...], str]) -> list[str]:
    """What `text` names from `phrases`, in order (the longest matching phrase wins at each position)."""
    tokens = tokenize(text).split()
    longest = max(len(phrase) for phrase in phrases)
    found, i = [], 0
    while i < len(tokens):
        for n in range(min(longest, len(tokens) - i), 0, -1):
            thing = phrases.get(tuple(tokens[i:i + n]))
            if thing is not None:
                found.append(thing)
                i += n
                break
        else:
            i += 1
    return found


def room_mentions(text: str) -> list[str]:
    """Room types named in `text`, in order."""
    return _mentions(text, _ROOMS)


def object_mentions(text: str) -> list[str]:
    """Object categories named in `text`, in order."""
    return _mentions(text, _OBJECTS)


def rooms_on_path(texts: Sequence[str], path_rooms: Sequence[set[str]]) -> dict[str, float]:
    """Fraction of room mentions whose room type the path visits; also mentions per instruction."""
    if len(texts) != len(path_rooms):
        raise ValueError(f"{len(texts)} texts but {len(path_rooms)} paths")
    mentions = on_path = naming = 0
    for text, rooms in zip(texts, path_rooms):
        named = room_mentions(text)
        mentions += len(named)
        on_path += sum(room in rooms for room in named)
        naming += bool(named)
    n = max(len(texts), 1)
    return {"rooms_on_path": on_path / mentions if mentions else float("nan"),
            "room_mentions": mentions, "room_mentions_per_instruction": mentions / n,
            "instructions_naming_a_room": naming / n}


def identical_outputs(texts: Sequence[str]) -> dict[str, float]:
    """Fraction of instructions shared word for word with another path's; and how many are distinct."""
    normal = [tokenize(t) for t in texts]
    counts = Counter(normal)
    shared = sum(1 for t in normal if counts[t] > 1)
    n = max(len(texts), 1)
    return {"identical_fraction": shared / n, "distinct": len(counts), "count": len(texts)}


def path_room_types(path: Sequence[str], rooms_of_scan: Mapping[str, str]) -> set[str]:
    """Room types the path's viewpoints lie in."""
    return {rooms_of_scan[vp] for vp in path if vp in rooms_of_scan}



def speaker_text_report(episodes: Sequence[Any], texts: Sequence[str],
                        rooms: Mapping[str, Mapping[str, str]]) -> dict[str, Any]:
    """Text metrics against the episodes' human instructions, rooms on path and identical outputs,
    for the speaker's `texts` (one per episode) and, as the reference figure, for the humans'."""
    if len(episodes) != len(texts):
        raise ValueError(f"{len(episodes)} episodes but {len(texts)} texts")
    keys = [str(ep.path_id) for ep in episodes]
    report: dict[str, Any] = {"paths": len(texts)}
    report["text"] = text_scores(dict(zip(keys, texts)), {k: list(ep.instructions) for k, ep in zip(keys, episodes)})
    report["identical"] = identical_outputs(texts)
    report["identical_human"] = identical_outputs([ep.instructions[0] for ep in episodes])
    if rooms:
        path_rooms = [path_room_types(ep.path, rooms.get(ep.scan, {})) for ep in episodes]
        report["rooms"] = rooms_on_path(texts, path_rooms)
        humans = [(text, r) for ep, r in zip(episodes, path_rooms) for text in ep.instructions]
        report["rooms_human"] = rooms_on_path([t for t, _ in humans], [r for _, r in humans])
    return report
