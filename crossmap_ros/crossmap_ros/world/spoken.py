"""Instructions as people say them: speech-recogniser style, polite wrappers, words the templates lack.

Three rewrites of an instruction, each deterministic given its random generator:
  asr       lower case, no punctuation (what a speech recogniser hands the robot);
  polite    wrapped in a request ("hey robot, could you ... thanks");
  synonyms  room names, verbs and stop words replaced by ones the generator's templates never use.
Two vocabularies that share no replacement word: HELD_OUT words only the robustness evaluation
uses (world/robustness.py), AUGMENT words only training-time augmentation uses (train/augment.py),
so a model trained with augmentation is still evaluated on words it never saw.
"""

from __future__ import annotations

import re
from collections.abc import Container, Mapping
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from crossmap_ros.world.procedural.instructions import ROOM_WORDS

_PUNCTUATION = re.compile(r"[^\w\s']|_")
_SPACES = re.compile(r"\s+")


@dataclass(frozen=True)
class Vocabulary:
    """Replacement words for the template words, and the phrases that wrap a request."""

    name: str
    rooms: Mapping[str, tuple[str, ...]]
    """room type -> names for it (every template name of that type is replaced by one of these)"""
    words: Mapping[str, tuple[str, ...]]
    """template verb or stop word (a whole word or phrase) -> replacements"""
    openers: tuple[str, ...]
    closers: tuple[str, ...]

    @cached_property
    def table(self) -> dict[str, tuple[str, ...]]:
        """Every replaceable template phrase (lower case) -> its replacements."""
        out = {word: options for word, options in self.words.items()}
        for room, names in ROOM_WORDS.items():
            for name in names:
                out[name] = self.rooms[room]
        return out

    @cached_property
    def pattern(self) -> re.Pattern[str]:
        """Whole-word, case-insensitive match of the template phrases, longest first."""
        phrases = sorted(self.table, key=len, reverse=True)
        return re.compile(r"\b(" + "|".join(re.escape(p) for p in phrases) + r")\b", re.IGNORECASE)

    def replacement_words(self) -> set[str]:
        """Every word this vocabulary may introduce (lower case, split on spaces)."""
        phrases = [*self.table.values()]
        words = {w for options in phrases for option in options for w in option.lower().split()}
        wrappers = " ".join((*self.openers, *self.closers)).lower()
        return words | set(_PUNCTUATION.sub(" ", wrappers).split())


HELD_OUT = Vocabulary(
    name="held_out",
    rooms={
        "kitchen": ("kitchenette",), "living room": ("sitting room", "front room"),
        "bedroom": ("sleeping room", "guest room"), "bathroom": ("washroom",),
        "hallway": ("passageway",), "dining room": ("dining area",), "office": ("workroom",),
        "laundry room": ("utility room",), "garage": ("carport",), "closet": ("cupboard",),
        "balcony": ("terrace",), "porch": ("veranda",), "family room": ("rec room",),
        "stairs": ("stairway",), "entryway": ("vestibule",),
    },
    words={
        "walk": ("stroll",), "go": ("travel",), "head": ("hurry",), "enter": ("get into",),
        "exit": ("get out of",), "leave": ("get out of",), "turn": ("swing",), "climb": ("ascend",),
        "stop": ("end up", "finish"), "wait": ("remain",), "halt": ("freeze",),
        "come to a stop": ("come to rest",), "make a u-turn": ("spin around",),
        "make a left turn": ("swing left",), "make a right turn": ("swing right",),
    },
    openers=("hey robot, could you", "excuse me robot, would you please", "robot, i'd like you to"),
    closers=("thanks", "thank you very much", "that's all"),
)

AUGMENT = Vocabulary(
    name="augment",
    rooms={
        "kitchen": ("cookhouse", "galley"), "living room": ("parlor", "lounge room"),
        "bedroom": ("bed room", "bedchamber"), "bathroom": ("powder room", "loo"),
        "hallway": ("passage", "gallery"), "dining room": ("dinner room", "dinette"),
        "office": ("home office", "studio"), "laundry room": ("linen room",),
        "garage": ("car shed",), "closet": ("storage room", "pantry"), "balcony": ("deck",),
        "porch": ("stoop", "patio"), "family room": ("playroom", "tv room"),
        "stairs": ("stairwell",), "entryway": ("mudroom", "front hall"),
    },
    words={
        "walk": ("wander",), "go": ("journey",), "head": ("dash",), "enter": ("pop into",),
        "exit": ("depart",), "leave": ("vacate",), "turn": ("pivot",), "climb": ("scale",),
        "stop": ("pause", "settle"), "wait": ("linger",), "halt": ("pull up",),
        "come to a stop": ("draw up",), "make a u-turn": ("double back",),
        "make a left turn": ("pivot left",), "make a right turn": ("pivot right",),
    },
    openers=("hi there, can you", "listen buddy, we need you to", "alright, kindly"),
    closers=("cheers", "appreciate it", "if you don't mind"),
)


def asr(text: str) -> str:
    """Lower case, punctuation removed (apostrophes inside words kept), single spaces."""
    return _SPACES.sub(" ", _PUNCTUATION.sub(" ", text.lower())).strip()


def polite(text: str, vocabulary: Vocabulary, rng: np.random.Generator) -> str:
    """The instruction as a request: opener + instruction (first letter lowered) + closer."""
    body = text.strip().rstrip(".!")
    body = body[:1].lower() + body[1:]
    opener = vocabulary.openers[int(rng.integers(len(vocabulary.openers)))]
    closer = vocabulary.closers[int(rng.integers(len(vocabulary.closers)))]
    return f"{opener} {body}, {closer}."


def synonyms(text: str, vocabulary: Vocabulary, rng: np.random.Generator, rate: float = 1.0,
             only: Container[str] | None = None) -> str:
    """Template phrases replaced (each with probability `rate`) by the vocabulary's words; with
    `only`, just the template phrases (lower case) it holds, to measure one kind of word at a time."""

    def swap(match: re.Match[str]) -> str:
        if only is not None and match.group(0).lower() not in only:
            return match.group(0)
        if rate < 1.0 and rng.random() >= rate:
            return match.group(0)
        options = vocabulary.table[match.group(0).lower()]
        word = options[int(rng.integers(len(options)))]
        return word[:1].upper() + word[1:] if match.group(0)[:1].isupper() else word

    return vocabulary.pattern.sub(swap, text)


def spoken(text: str, vocabulary: Vocabulary, rng: np.random.Generator,
           only: Container[str] | None = None) -> str:
    """All three at once: synonyms, then the polite wrapper, then speech-recogniser output."""
    return asr(polite(synonyms(text, vocabulary, rng, only=only), vocabulary, rng))


REWRITES = ("asr", "polite", "synonyms", "spoken", "misheard")
"""misheard: world/misheard.py's seeded recogniser errors (split, joined, slipped, sound-alike words)."""


def rewrite(kind: str, text: str, vocabulary: Vocabulary, rng: np.random.Generator,
            only: Container[str] | None = None) -> str:
    """One named rewrite of `text` (see REWRITES); `only` limits the synonym swaps (`synonyms`)."""
    if kind == "misheard":
        from crossmap_ros.world.misheard import misheard  # it builds on asr(), defined here

        return misheard(text, rng)
    if kind == "asr":
        return asr(text)
    if kind == "polite":
        return polite(text, vocabulary, rng)
    if kind == "synonyms":
        return synonyms(text, vocabulary, rng, only=only)
    if kind == "spoken":
        return spoken(text, vocabulary, rng, only=only)
    raise ValueError(f"unknown rewrite {kind!r}; choose from {REWRITES}")
