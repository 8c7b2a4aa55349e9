"""General knowledge of words: a word or phrase the navigator never trained on, placed onto one it
knows through WordNet's relations, never through a list of words.

The known words are the lexicon's (the training instructions', model/lexicon.py) and the known
phrases its training bigrams that WordNet lists as one lemma ("living room", "dining room").
A span of one to three words that holds a word the lexicon lacks (or a pair of known words that
training never put together) and that WordNet lists as a noun or verb lemma is placed so:
  1. its senses s, each weighted by its sense-tagged count relative to the span's most used
     sense (add-one), times the share of the known words' senses in s's lexicographer file
     (noun.artifact, verb.motion, ...: the navigator's domain); senses under MIN_SENSE of the
     best are dropped ("can" as a toilet);
  2. the synsets within two steps of s: s itself (synonyms, distance 0), its hypernyms and
     hyponyms (1), their hypernyms and the hypernyms' other hyponyms (2);
  3. each such synset r that is one of a known word k's main senses (weight at least MIN_SENSE,
     weighted as in 1, and listing k itself, not a base form: the known "left" is a direction,
     not the past of "leave") scores weight(s) * weight(r | k) * DECAY**d;
  4. a noun synset that is an ancestor of another known word's sense ("room" above "kitchen") is
     a category, not a place, and counts only as a synonym;
  5. the best known word must score at least MIN_SCORE and MARGIN times the best one reached
     through a synset unrelated to its own (two rooms equally near leave the span unplaced).
The constants were set on the training-side augmentation vocabulary (world/spoken.AUGMENT) placed
against the generator's words, never on the held-out vocabulary the robustness copies use.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

DECAY = 0.5
MIN_SCORE = 0.2
MIN_SENSE = 0.5
MARGIN = 1.5
MAX_SPAN = 3
CACHE_SIZE = 4096
DOMAIN_FLOOR = 0.01
POS = ("n", "v")


@dataclass(frozen=True)
class Placement:
    known: str
    """The known word or phrase the span is read as."""
    score: float
    relation: str
    """How it was found, e.g. "synonym (bedroom.n.01)" or "1 step(s) from galley.n.04 (kitchen.n.01)"."""


def _up(synset: Any) -> list[Any]:
    """The synset's hypernyms, instance hypernyms included ("a kind of", "an instance of")."""
    return synset.hypernyms() + synset.instance_hypernyms()


def _lemma_name(text: str) -> str:
    return text.lower().replace(" ", "_")


class Knowledge:
    """WordNet's view of a lexicon: which known word, if any, an unknown span means."""

    def __init__(self, wordnet: Any, words: Iterable[str], phrases: Iterable[str] = ()) -> None:
        self._wn = wordnet
        self.words = frozenset(w.lower() for w in words)
        self.phrases = frozenset(p.lower() for p in phrases)
        # In sorted order: equal scores (two known synonyms of one synset, "go" and "move" for
        # "travel") go to the first word met, so the reading must not depend on set order, which
        # Python's string hashing changes from process to process.
        known = sorted(w for w in self.words if len(w) > 1) + sorted(p for p in self.phrases if self._is_lemma(p))
        self._senses_of: dict[Any, list[tuple[str, float]]] = defaultdict(list)
        """synset -> [(known word or phrase, the synset's weight among its senses)]"""
        for k in known:
            for synset, p in self._weighted_senses(k, exact=True):
                if p >= MIN_SENSE:  # only a known word's main senses are what the model learnt it as
                    self._senses_of[synset].append((k, p))
        self._categories = self._find_categories()
        self._domain = self._lexname_prior()
        self._placed: dict[str, Placement | None] = {}

    def _is_lemma(self, text: str) -> bool:
        return any(self._wn.synsets(_lemma_name(text), pos=pos) for pos in POS)

    def _weighted_senses(self, text: str, exact: bool = False) -> list[tuple[Any, float]]:
        """Noun and verb senses of `text`, each with its tagged count relative to the most used
        sense's (add-one); `exact` keeps only synsets listing `text` itself, not a base form
        (the known word "left" is a direction, not the past of "leave")."""
        name = _lemma_name(text)
        senses = [s for pos in POS for s in self._wn.synsets(name, pos=pos)
                  if not exact or any(lemma.name().lower() == name for lemma in s.lemmas())]
        counts = []
        for synset in senses:
            forms = {name, *(self._wn.morphy(name, synset.pos()) or "").split()}
            counts.append(sum(lemma.count() for lemma in synset.lemmas() if lemma.name().lower() in forms))
        top = max(counts, default=0) + 1
        return [(s, (c + 1) / top) for s, c in zip(senses, counts)]

    def _lexname_prior(self) -> dict[str, float]:
        """How the known words' senses spread over WordNet's lexicographer files (noun.artifact,
        verb.motion, ...): the domain the navigator's words live in."""
        mass: dict[str, float] = defaultdict(float)
        for synset, owners in self._senses_of.items():
            mass[synset.lexname()] += sum(p for _, p in owners)
        total = sum(mass.values()) or 1.0
        return {name: value / total for name, value in mass.items()}

    def _domain_senses(self, text: str) -> list[tuple[Any, float]]:
        """`_weighted_senses` reweighted by the domain: P(s | text) * (prior(lexname(s)) + DOMAIN_FLOOR)."""
        weighted = [(s, p * (self._domain.get(s.lexname(), 0.0) + DOMAIN_FLOOR)) for s, p in self._weighted_senses(text)]
        top = max((p for _, p in weighted), default=1.0)
        return [(s, p / top) for s, p in weighted]

    def _find_categories(self) -> frozenset[Any]:
        """Known noun synsets that are ancestors of another known word's noun sense."""
        categories = set()
        for synset, owners in self._senses_of.items():
            if synset.pos() != "n":
                continue
            names = {k for k, _ in owners}
            for ancestor in synset.closure(_up):
                if ancestor in self._senses_of and {k for k, _ in self._senses_of[ancestor]} - names:
                    categories.add(ancestor)
        return frozenset(categories)

    @staticmethod
    def _neighbourhood(synset: Any) -> dict[Any, int]:
        """Synsets within two steps (see the module docstring) -> their distance, nearest first and
        by name within a distance: NLTK lists related synsets in an order that changes from process
        to process, and the first of two equal scores wins (`_place`)."""
        near = {synset: 0}
        ups = _up(synset)
        for other in (*ups, *synset.hyponyms()):
            near.setdefault(other, 1)
        for up in ups:
            for other in (*up.hypernyms(), *up.hyponyms()):
                near.setdefault(other, 2)
        return dict(sorted(near.items(), key=lambda item: (item[1], item[0].name())))

    def is_candidate(self, words: tuple[str, ...]) -> bool:
        """Whether a span is one to place: holds an unknown word, or a pair of known words that
        training never put together, and WordNet lists it as a lemma."""
        words = tuple(w.lower() for w in words)
        if not 1 <= len(words) <= MAX_SPAN:
            return False
        if all(w in self.words for w in words):
            pairs = {f"{a} {b}" for a, b in zip(words, words[1:])}
            if not self.phrases or pairs <= self.phrases:
                return False  # training used every pair of it ("walk out of"): the model knows it
        return self._is_lemma(" ".join(words))

    def place(self, text: str) -> Placement | None:
        """The known word or phrase `text` (an unknown word or phrase) means, or None (cached: a
        robot hears the same words again)."""
        if text not in self._placed:
            if len(self._placed) >= CACHE_SIZE:
                self._placed.clear()
            self._placed[text] = self._place(text)
        return self._placed[text]

    def _place(self, text: str) -> Placement | None:
        best: dict[str, tuple[float, Any, str]] = {}  # known word -> its best score, synset, relation
        for sense, p_sense in self._domain_senses(text):
            if p_sense < MIN_SENSE:
                continue  # a rare sense of the span in this domain ("can" as a toilet)
            for reached, distance in self._neighbourhood(sense).items():
                if reached not in self._senses_of or (distance and reached in self._categories):
                    continue
                for known, p_known in self._senses_of[reached]:
                    score = p_sense * p_known * DECAY ** distance
                    if score > best.get(known, (0.0,))[0]:
                        relation = "synonym" if distance == 0 else f"{distance} step(s) from {sense.name()}"
                        best[known] = (score, reached, relation)
        if not best:
            return None
        known, (score, synset, relation) = max(best.items(), key=lambda item: item[1][0])
        related = {synset, *synset.closure(_up), *synset.closure(lambda s: s.hyponyms())}
        rival = max((s for _, (s, r, _) in best.items() if r not in related), default=0.0)
        if score < MIN_SCORE or score < MARGIN * rival:
            return None
        return Placement(known, score, f"{relation} ({synset.name()})")
