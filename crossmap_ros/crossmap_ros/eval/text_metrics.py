"""Text metrics for generated instructions: BLEU-1..4, ROUGE-L, CIDEr and a SPICE-style approximation.

BLEU, ROUGE-L and CIDEr are pycocoevalcap's scorers (pure Python). Instead of the Java PTB tokenizer
that COCO evaluation normally runs first, text is tokenised here by a simple deterministic rule
(`tokenize`): lowercase, apostrophes removed, every run of characters other than a-z and 0-9 is a
separator. Scores are therefore close to, not identical with, PTB-tokenised COCO scores.

Scales: BLEU, ROUGE-L and SPICE_approx on 0..1; CIDEr as pycocoevalcap gives it (0..10: a candidate
equal to its reference scores 10 when its n-grams are rare in the corpus); SPICE_approx_100 is
SPICE_approx on 0..100. SPICE_approx is not official SPICE (see `eval.spice_approx`).
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence

from pycocoevalcap.bleu.bleu import Bleu
from pycocoevalcap.cider.cider import Cider
from pycocoevalcap.rouge.rouge import Rouge

from crossmap_ros.eval.spice_approx import spice_approx

_SEPARATORS = re.compile(r"[^a-z0-9]+")


def tokenize(text: str) -> str:
    """Lowercase, drop apostrophes, split on anything but a-z0-9; tokens joined by single spaces."""
    return " ".join(t for t in _SEPARATORS.split(text.lower().replace("'", "")) if t)


def _tokenized(candidates: Mapping[str, str], references: Mapping[str, Sequence[str]]
               ) -> tuple[dict[str, list[str]], dict[str, list[str]]]:
    """pycocoevalcap's (gts, res) inputs; rejects missing keys and empty texts by key."""
    res, gts = {}, {}
    for key, candidate in candidates.items():
        if key not in references or not references[key]:
            raise ValueError(f"{key}: no reference instructions")
        res[key] = [tokenize(candidate)]
        gts[key] = [tokenize(r) for r in references[key]]
        if not res[key][0] or not all(gts[key]):
            raise ValueError(f"{key}: empty text after tokenisation")
    if not res:
        raise ValueError("no candidates to score")
    return gts, res


def coco_scores(candidates: Mapping[str, str],
                references: Mapping[str, Sequence[str]]) -> dict[str, float]:
    """Corpus BLEU-1..4, mean ROUGE-L and CIDEr of candidates (key -> text) against references."""
    gts, res = _tokenized(candidates, references)
    bleu, _ = Bleu(4).compute_score(gts, res, verbose=0)
    rouge, _ = Rouge().compute_score(gts, res)
    cider, _ = Cider().compute_score(gts, res)
    scores = {f"BLEU-{n}": float(b) for n, b in enumerate(bleu, start=1)}
    scores.update({"ROUGE-L": float(rouge), "CIDEr": float(cider)})
    return scores


def text_scores(candidates: Mapping[str, str],
                references: Mapping[str, Sequence[str]]) -> dict[str, float]:
    """All text metrics: `coco_scores` plus SPICE_approx (0..1) and SPICE_approx_100 (0..100)."""
    scores = coco_scores(candidates, references)
    spice = spice_approx(candidates, references)
    scores.update({"SPICE_approx": spice.score, "SPICE_approx_100": spice.score_100})
    return scores
