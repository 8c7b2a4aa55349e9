"""How general knowledge reads a vocabulary's replacement words (not a test): for every room name
of a world/spoken.py vocabulary, whether the lexicon with WordNet (model/knowledge.py) reads it
as a name of the same room, of another room, or leaves it unplaced; for its verbs and stop
words, whether they are placed at all. Counts only: the words themselves are not printed, so the
held-out vocabulary can be measured without writing it into a table.

    .venv/bin/python bench/knowledge_coverage.py --checkpoint crossmap_ros/crossmap_ros/weights/embedded/cmt \
        [--vocabulary held_out|augment]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from crossmap_ros.model.lexicon import load_lexicon
from crossmap_ros.world.procedural.instructions import ROOM_WORDS
from crossmap_ros.world.spoken import AUGMENT, HELD_OUT

VOCABULARIES = {"held_out": HELD_OUT, "augment": AUGMENT}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--checkpoint", type=Path, required=True)
    parser.add_argument("--vocabulary", choices=sorted(VOCABULARIES), default="held_out")
    args = parser.parse_args()
    lexicon = load_lexicon(args.checkpoint)
    if lexicon is None:
        raise SystemExit(f"{args.checkpoint} has no lexicon.json")
    vocabulary = VOCABULARIES[args.vocabulary]
    names = {room: {n.lower() for n in ROOM_WORDS[room]} for room in ROOM_WORDS}
    rooms = {"already known": 0, "same room": 0, "another room": 0, "unplaced": 0}
    for room, replacements in vocabulary.rooms.items():
        for phrase in replacements:
            if all(lexicon.known(w) for w in phrase.split()):
                rooms["already known"] += 1
                continue
            read = lexicon.read(f"go to the {phrase} now").text.removeprefix("go to the ").removesuffix(" now")
            others = {r for r, n in names.items() if read in n and r != room}
            rooms["same room" if read in names[room] else "another room" if others else "unplaced"] += 1
    words = {"already known": 0, "placed": 0, "unplaced": 0}
    for replacements in vocabulary.words.values():
        for phrase in replacements:
            reading = lexicon.read(phrase)
            known = all(lexicon.known(w) for w in phrase.split())
            words["already known" if known else "unplaced" if reading.unknown else "placed"] += 1
    print(json.dumps({"vocabulary": args.vocabulary, "reading": lexicon.knowledge_note,
                      "room names": rooms, "verbs and stop words": words}, indent=1))


if __name__ == "__main__":
    main()
