"""The words a navigator was trained on, and how a misheard or unknown word is mapped onto them.

A speech front end splits, joins and misspells words ("bath room", "livingroom", "kitchin"); the
model only ever saw its training instructions' words. `Lexicon.read` rewrites each word it does
not know, in this order, and leaves every known word (and all punctuation) as it was:
  join   a word and the next one together are a known word ("bath room" -> "bathroom");
  know   with general knowledge (model/knowledge.py, WordNet), a span of one to three words that
         holds an unknown word, or a bigram training never used, is read as the known word or
         phrase WordNet relates it to ("bedchamber" -> "bedroom", "wander" -> "go");
  split  the word is two known words run together ("livingroom" -> "living room");
  fuzzy  exactly one known word is nearest within `max_edits` letter edits (insert, delete,
         substitute, swap two neighbours): 1 for 4-7 letters, 2 from 8 ("kitchin" -> "kitchen");
         two equally near words leave it unknown.
What is still unknown is returned, so the robot can say which words it did not understand. The
lexicon is stored beside the weights as lexicon.json (`write_lexicon`): the training instructions'
words and their bigrams, so it names no test word; the same rule runs on the robot, in evaluation
and on training instructions read through a checkpoint (TrainingWorld.load).
"""

from __future__ import annotations

import json
import re
from collections import Counter
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

from crossmap_ros.world.r2r import Episode

from .knowledge import MAX_SPAN, Knowledge
from .wordnet import open_wordnet

LEXICON_FILE = "lexicon.json"
_WORD = re.compile(r"[A-Za-z]+(?:'[A-Za-z]+)?")


@dataclass(frozen=True)
class Reading:
    text: str
    """The instruction with the misheard words mapped onto known ones."""
    unknown: tuple[str, ...]
    """Words (lower case, in order, once each) that neither the lexicon nor the rule could place."""


class Lexicon:
    """The set of known words (lower case) and the reading rule of the module docstring."""

    def __init__(self, words: Iterable[str], phrases: Iterable[str] = (), knowledge: Knowledge | None = None,
                 knowledge_note: str = "no general knowledge") -> None:
        self.words = frozenset(w.lower() for w in words)
        self.phrases = frozenset(p.lower() for p in phrases)
        """Bigrams of the training instructions ("living room"): a known pair WordNet is not asked about."""
        self.knowledge = knowledge
        self.knowledge_note = knowledge_note
        """What general knowledge this lexicon reads with, or why it has none (for startup logs)."""
        self._sorted = sorted(self.words)

    @classmethod
    def from_texts(cls, texts: Iterable[str]) -> Lexicon:
        texts = list(texts)
        return cls((w.lower() for text in texts for w in _WORD.findall(text)), training_bigrams(texts))

    def with_general_knowledge(self) -> Lexicon:
        """This lexicon reading with WordNet (model/knowledge.py), or as it is, with the reason,
        where the database or NLTK is missing."""
        wordnet, why = open_wordnet()
        if wordnet is None:
            return Lexicon(self.words, self.phrases, None, f"no general knowledge: {why}")
        return Lexicon(self.words, self.phrases, Knowledge(wordnet, self.words, self.phrases),
                       "general knowledge from WordNet 3.0")

    def known(self, word: str) -> bool:
        return word.lower() in self.words

    def _fuzzy(self, word: str) -> str | None:
        """The one known word nearest by edit distance, within MAX_EDITS for the word's length."""
        allowed = max_edits(len(word))
        if allowed == 0:
            return None
        near = [(edit_distance(word, w, allowed), w) for w in self._sorted if abs(len(w) - len(word)) <= allowed]
        near = sorted((d, w) for d, w in near if d <= allowed)
        if not near or (len(near) > 1 and near[1][0] == near[0][0]):
            return None  # nothing near, or two words equally near: not a guess to act on
        return near[0][1]

    def _split(self, word: str) -> str | None:
        cuts = sorted(range(2, len(word) - 1), key=lambda i: abs(2 * i - len(word)))  # middle first
        for i in cuts:
            if word[:i] in self.words and word[i:] in self.words:
                return f"{word[:i]} {word[i:]}"
        return None

    def _joins(self, text: str, m: re.Match[str], nxt: re.Match[str] | None) -> bool:
        """Whether word `m` and the next, one space apart, are one known word split in two (and
        not two known words: "living room" stays, "bath room" joins)."""
        if nxt is None or text[m.end():nxt.start()] != " ":
            return False
        joined = (m.group(0) + nxt.group(0)).lower()
        return joined in self.words and not (self.known(m.group(0)) and self.known(nxt.group(0)))

    def _known_span(self, text: str, matches: list[re.Match[str]], i: int) -> tuple[str, int] | None:
        """General knowledge's reading of the longest span from word i it places: (known word or
        phrase, words used), or None."""
        if self.knowledge is None:
            return None
        for n in range(min(MAX_SPAN, len(matches) - i), 0, -1):
            span = matches[i:i + n]
            if any(text[a.end():b.start()] != " " for a, b in zip(span, span[1:])):
                continue  # a phrase is words one space apart, not across punctuation
            words = tuple(m.group(0).lower() for m in span)
            if self.knowledge.is_candidate(words):
                placement = self.knowledge.place(" ".join(words))
                if placement is not None:
                    return placement.known, n
        return None

    def read(self, text: str) -> Reading:
        """`text` with every word it does not know joined, placed, split or matched where the rule can."""
        matches = list(_WORD.finditer(text))
        pieces, unknown, last, i = [], [], 0, 0
        while i < len(matches):
            m = matches[i]
            word = m.group(0).lower()
            replacement, end = None, m.end()
            nxt = matches[i + 1] if i + 1 < len(matches) else None
            joins = self._joins(text, m, nxt)
            known_span = None if joins else self._known_span(text, matches, i)
            if joins:
                replacement, end, i = word + nxt.group(0).lower(), nxt.end(), i + 1
            elif known_span is not None:
                replacement, used = known_span
                end, i = matches[i + used - 1].end(), i + used - 1
            elif not self.known(word):
                replacement = self._split(word) or self._fuzzy(word)
                if replacement is None and word not in unknown:
                    unknown.append(word)
            pieces.append(text[last:m.start()] + (m.group(0) if replacement is None else replacement))
            last, i = end, i + 1
        pieces.append(text[last:])
        return Reading("".join(pieces), tuple(unknown))


def read_episodes(lexicon: Lexicon | None, episodes: Sequence[Episode]) -> list[Episode]:
    """Copies of `episodes` whose instructions are read as the robot reads them (evaluation)."""
    if lexicon is None:
        return list(episodes)
    return [ep.with_instructions([lexicon.read(text).text for text in ep.instructions]) for ep in episodes]


def max_edits(letters: int) -> int:
    """Letter edits a word of this length may be away from a known one and still be read as it."""
    return 0 if letters < 4 else 1 if letters < 8 else 2


def edit_distance(a: str, b: str, limit: int) -> int:
    """Damerau-Levenshtein distance (adjacent swaps count one), or limit + 1 once it exceeds limit."""
    previous2, previous = None, list(range(len(b) + 1))
    for i, ca in enumerate(a, 1):
        row = [i] + [0] * len(b)
        for j, cb in enumerate(b, 1):
            row[j] = min(previous[j] + 1, row[j - 1] + 1, previous[j - 1] + (ca != cb))
            if previous2 is not None and i > 1 and j > 1 and ca == b[j - 2] and a[i - 2] == cb:
                row[j] = min(row[j], previous2[j - 2] + 1)
        if min(row) > limit:
            return limit + 1
        previous2, previous = previous, row
    return previous[-1]


def training_bigrams(texts: Iterable[str], min_count: int = 2) -> set[str]:
    """Adjacent word pairs (lower case, one space apart) used at least `min_count` times."""
    counts: Counter[str] = Counter()
    for text in texts:
        matches = list(_WORD.finditer(text))
        counts.update(f"{a.group(0)} {b.group(0)}".lower() for a, b in zip(matches, matches[1:])
                      if text[a.end():b.start()] == " ")
    return {pair for pair, n in counts.items() if n >= min_count}


def write_lexicon(checkpoint: Path, texts: Iterable[str], source: str) -> Path:
    """CHECKPOINT/lexicon.json: the words and bigrams of `texts` (the training instructions) and their source."""
    lexicon = Lexicon.from_texts(texts)
    path = Path(checkpoint) / LEXICON_FILE
    record = {"source": source, "words": sorted(lexicon.words), "phrases": sorted(lexicon.phrases)}
    path.write_text(json.dumps(record, indent=0) + "\n")
    return path


def load_lexicon(checkpoint: Path, general_knowledge: bool = True) -> Lexicon | None:
    """The lexicon stored beside a checkpoint's weights (reading with WordNet where the system has
    it, unless `general_knowledge` is False), or None for a checkpoint without one. A file from
    before bigrams were stored has no "phrases": general knowledge then asks only about spans
    holding an unknown word."""
    path = Path(checkpoint) / LEXICON_FILE
    if not path.is_file():
        return None
    try:
        record = json.loads(path.read_text())
        words, phrases = record["words"], record.get("phrases", [])
    except (ValueError, KeyError, TypeError, AttributeError) as error:
        raise ValueError(f"{path}: not a lexicon file ({error})") from None
    for name, value in (("words", words), ("phrases", phrases)):
        if not isinstance(value, list) or not all(isinstance(w, str) for w in value):
            raise ValueError(f"{path}: '{name}' must be a list of strings")
    lexicon = Lexicon(words, phrases)
    return lexicon.with_general_knowledge() if general_knowledge else lexicon
