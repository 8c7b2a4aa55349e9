"""Instructions as a speech recogniser mishears them: a seeded error rule over letters, not a word list.

The rule (what `misheard` does, in this order): the text goes through `spoken.asr` (lower case, no
punctuation), then each word of three or more letters is hit with probability `rate` by one error
drawn uniformly from four kinds, each a way recognisers are known to fail on words they half-know:
  split        a word of six or more letters is cut in two at an inner position ("bath room");
  join         the word is fused with the next one ("livingroom", "turnleft");
  slip         one letter slips: a vowel becomes another vowel, a letter is dropped, or doubled
               ("kitchin", "rom", "hallway" -> "halllway");
  sound-alike  one spelling is swapped for one that sounds the same (ph/f, ck/k, ee/ea, ou/ow,
               tion/shun, c/k before a, o, u), when the word has one; else a slip.
It never names a word, so it applies to any vocabulary, and the held-out copy it makes
(`val_unseen_misheard`, world/robustness.py) is a test no model is tuned on.
"""

from __future__ import annotations

import numpy as np

from crossmap_ros.world.spoken import asr

VOWELS = "aeiou"
SOUND_ALIKE = (("ph", "f"), ("ck", "k"), ("ee", "ea"), ("ea", "ee"), ("ou", "ow"), ("tion", "shun"),
               ("ca", "ka"), ("co", "ko"), ("cu", "ku"))
"""Spellings a recogniser writes for the same sound (either direction is an error)."""
MIN_LETTERS = 3
MIN_SPLIT = 6


def _slip(word: str, rng: np.random.Generator) -> str:
    i = int(rng.integers(1, len(word)))  # never the first letter: recognisers keep onsets
    kind = int(rng.integers(3))
    if kind == 0 and word[i] in VOWELS:
        return word[:i] + str(rng.choice([v for v in VOWELS if v != word[i]])) + word[i + 1:]
    if kind == 1:
        return word[:i] + word[i + 1:]
    return word[:i] + word[i] + word[i:]


def _sound_alike(word: str, rng: np.random.Generator) -> str:
    options = [(a, b) for a, b in SOUND_ALIKE if a in word]
    if not options:
        return _slip(word, rng)
    a, b = options[int(rng.integers(len(options)))]
    return word.replace(a, b, 1)


def misheard(text: str, rng: np.random.Generator, rate: float = 0.15) -> str:
    """`text` with recogniser errors (see the module docstring); deterministic given `rng`."""
    words = asr(text).split()
    out: list[str] = []
    i = 0
    while i < len(words):
        word = words[i]
        if len(word) < MIN_LETTERS or not word.isalpha() or rng.random() >= rate:
            out.append(word)
            i += 1
            continue
        kind = int(rng.integers(4))
        if kind == 0 and len(word) >= MIN_SPLIT:
            cut = int(rng.integers(2, len(word) - 1))
            out += [word[:cut], word[cut:]]
        elif kind == 1 and i + 1 < len(words) and words[i + 1].isalpha():
            out.append(word + words[i + 1])
            i += 1
        elif kind == 3:
            out.append(_sound_alike(word, rng))
        else:
            out.append(_slip(word, rng))
        i += 1
    return " ".join(out)
