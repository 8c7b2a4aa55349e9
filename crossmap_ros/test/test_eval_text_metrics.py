"""Text metrics on hand-checked examples: BLEU, ROUGE-L, CIDEr (pycocoevalcap) and SPICE-style F1."""

from __future__ import annotations

import math

import pytest

from crossmap_ros.eval.spice_approx import sentence_tuples, spice_approx, tuple_f1
from crossmap_ros.eval.text_metrics import coco_scores, text_scores, tokenize

CORPUS = {"a": "Walk past the red couch.", "b": "Turn left at the kitchen door.",
          "c": "Stop next to a bed."}


def test_tokenize_is_lowercase_words() -> None:
    assert tokenize("Walk past the Couch, don't stop!  Turn-left.") == \
        "walk past the couch dont stop turn left"


def test_identical_sentences_score_top_marks() -> None:
    scores = text_scores(CORPUS, {k: [v] for k, v in CORPUS.items()})
    for key in ("BLEU-1", "BLEU-4", "ROUGE-L", "SPICE_approx"):
        assert scores[key] == pytest.approx(1.0)
    assert scores["CIDEr"] == pytest.approx(10.0)  # pycocoevalcap's 0..10 scale
    assert scores["SPICE_approx_100"] == pytest.approx(100.0)


def test_disjoint_sentences_score_zero() -> None:
    scores = text_scores({"a": "walk past the red couch"}, {"a": ["stop at a green bed"]})
    for key in ("BLEU-1", "BLEU-4", "ROUGE-L", "CIDEr", "SPICE_approx"):
        assert scores[key] == pytest.approx(0.0, abs=1e-9)


def test_bleu_by_hand() -> None:
    # n-gram precisions of "the cat sat on the mat" vs "the cat sat on a mat": 5/6, 3/5, 2/4, 1/3;
    # equal lengths, so no brevity penalty.
    scores = coco_scores({"a": "the cat sat on the mat"}, {"a": ["the cat sat on a mat"]})
    assert scores["BLEU-1"] == pytest.approx(5 / 6)
    assert scores["BLEU-4"] == pytest.approx((5 / 6 * 3 / 5 * 2 / 4 * 1 / 3) ** 0.25)


def test_rouge_l_by_hand() -> None:
    # LCS "cat sat on the mat" = 5 of 6 candidate and 7 reference tokens; F with beta = 1.2.
    scores = coco_scores({"a": "the cat sat on the mat"}, {"a": ["a cat sat on the mat today"]})
    p, r, b2 = 5 / 6, 5 / 7, 1.2 ** 2
    assert scores["ROUGE-L"] == pytest.approx((1 + b2) * p * r / (r + b2 * p))


def test_cider_idf_vanishes_on_a_single_item() -> None:
    # Every reference n-gram occurs in all (one) documents: idf = log(1/1) = 0.
    scores = coco_scores({"a": "walk past the red couch"}, {"a": ["walk past the red couch"]})
    assert scores["CIDEr"] == 0.0


def test_spice_tuples_of_a_simple_sentence() -> None:
    assert sentence_tuples("A tall man rides a brown horse.") == {
        ("man",), ("horse",), ("man", "tall"), ("horse", "brown"), ("man", "rides", "horse")}


def test_spice_ignores_pronouns_and_determiners() -> None:
    tuples = sentence_tuples("You will see a wooden door.")
    assert tuples == {("door",), ("door", "wooden")}


def test_spice_f1_by_hand() -> None:
    # Candidate {man, horse, (man rides horse)} vs reference {man, horse, (horse, brown)}: 2 of 3.
    assert tuple_f1(sentence_tuples("a man rides a horse"),
                    sentence_tuples("a man and a brown horse")) == pytest.approx(2 / 3)
    result = spice_approx({"x": "a man rides a horse"},
                          {"x": ["a man and a brown horse", "a man rides a horse"]})
    assert result.score == pytest.approx(2 * (1 * 3 / 4) / (1 + 3 / 4))  # P = 3/3, R = 3/4
    assert result.score_100 == pytest.approx(100 * result.score)


def test_missing_or_empty_texts_are_rejected() -> None:
    with pytest.raises(ValueError, match="b: no reference"):
        coco_scores({"b": "go"}, {"a": ["go"]})
    with pytest.raises(ValueError, match="a: empty text"):
        coco_scores({"a": "!!"}, {"a": ["go"]})
    assert not math.isnan(tuple_f1(frozenset(), frozenset()))
