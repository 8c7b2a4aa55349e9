"""Misheard words read as the training words (model/lexicon.py) and the misheard copy that tests it
(world/misheard.py): the rule's cases by hand, identity on known text, and the stored file."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from crossmap_ros.model.lexicon import LEXICON_FILE, Lexicon, edit_distance, load_lexicon, write_lexicon
from crossmap_ros.world.misheard import misheard
from crossmap_ros.world.spoken import REWRITES, rewrite, HELD_OUT

TRAINING = ["Walk out of the bathroom, turn left into the living room.", "Go down the stairs to the kitchen.",
            "Stop next to the sink in the hallway.", "Exit the bedroom, then wait by the door."]


@pytest.fixture()
def lexicon() -> Lexicon:
    return Lexicon.from_texts(TRAINING)


def test_known_text_is_read_unchanged(lexicon: Lexicon) -> None:
    for text in TRAINING:
        assert lexicon.read(text).text == text and lexicon.read(text).unknown == ()


@pytest.mark.parametrize("heard, read", [
    ("walk out of the bath room", "walk out of the bathroom"),          # join: a part is unknown
    ("turn left into the livingroom", "turn left into the living room"),  # split into two known words
    ("go to the kitchin", "go to the kitchen"),                          # one edit
    ("stop in the halway", "stop in the hallway"),                       # one edit (a dropped letter)
    ("exit the bedroom then wait by the dor", "exit the bedroom then wait by the dor"),  # 3 letters: no guess
    ("Walk, then STOP next to the snik.", "Walk, then STOP next to the sink."),  # a swap; case and commas kept
])
def test_misheard_words_are_read_as_known_ones(lexicon: Lexicon, heard: str, read: str) -> None:
    assert lexicon.read(heard).text == read


def test_what_it_cannot_place_is_named_once_in_order(lexicon: Lexicon) -> None:
    reading = lexicon.read("stroll to the kitchenette, then stroll to the dor")
    assert reading.unknown == ("stroll", "kitchenette", "dor")
    assert reading.text == "stroll to the kitchenette, then stroll to the dor"


def test_two_equally_near_words_are_no_guess() -> None:
    assert Lexicon(["cat", "cart", "card"]).read("carx").unknown == ("carx",)  # cart and card both one edit


def test_edit_distance_counts_swaps_as_one_and_stops_at_the_limit() -> None:
    assert edit_distance("kitchen", "kitchen", 2) == 0 and edit_distance("kitchin", "kitchen", 2) == 1
    assert edit_distance("hte", "the", 2) == 1 and edit_distance("bedroom", "bathroom", 1) == 2


def test_the_lexicon_file_round_trips_and_bad_files_are_named(tmp_path: Path) -> None:
    path = write_lexicon(tmp_path, TRAINING, "four sentences")
    assert path.name == LEXICON_FILE and json.loads(path.read_text())["source"] == "four sentences"
    assert load_lexicon(tmp_path).words == Lexicon.from_texts(TRAINING).words
    assert load_lexicon(tmp_path / "absent") is None
    path.write_text('{"words": "kitchen"}')
    with pytest.raises(ValueError, match="must be a list of strings"):
        load_lexicon(tmp_path)


def test_the_misheard_rewrite_is_seeded_and_changes_words() -> None:
    text = "Walk out of the bathroom, turn left into the living room and stop at the kitchen sink."
    a = misheard(text, np.random.default_rng(3), rate=0.5)
    assert a == misheard(text, np.random.default_rng(3), rate=0.5)
    assert a != misheard(text, np.random.default_rng(4), rate=0.5)
    assert a == a.lower() and "," not in a and a.split() != text.lower().replace(",", "").rstrip(".").split()
    assert misheard(text, np.random.default_rng(0), rate=0.0) == "walk out of the bathroom turn left into the " \
                                                                 "living room and stop at the kitchen sink"
    assert REWRITES[-1] == "misheard"  # appended: the other copies keep their seeds
    assert rewrite("misheard", text, HELD_OUT, np.random.default_rng(3)) == misheard(text, np.random.default_rng(3))
