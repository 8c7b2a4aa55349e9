"""General knowledge of words (model/knowledge.py over model/wordnet.py): how an unknown word is
placed onto a known one, and when it is left unplaced. Words here are the training-side
augmentation vocabulary's or plain English, never world/spoken.HELD_OUT's."""

from __future__ import annotations

from pathlib import Path

import pytest

from crossmap_ros.model.knowledge import Knowledge
from crossmap_ros.model.lexicon import Lexicon, load_lexicon, write_lexicon
from crossmap_ros.model.wordnet import LEXNAMES_TEXT, WORDNET_ENV, open_wordnet, wordnet_folder
from crossmap_ros.world.spoken import HELD_OUT

WORDNET, WHY = open_wordnet()
needs_wordnet = pytest.mark.skipif(WORDNET is None, reason=f"needs WordNet: {WHY}")

ROOMS = ("kitchen", "bedroom", "bathroom", "restroom", "hallway", "office", "room", "closet", "porch", "balcony")
VERBS = ("walk", "go", "turn", "stop", "halt", "wait", "leave", "left", "exit")
PHRASES = ("dining room", "living room", "family room")


@pytest.fixture(scope="module")
def knowledge() -> Knowledge:
    if WORDNET is None:
        pytest.skip(f"needs WordNet: {WHY}")
    return Knowledge(WORDNET, (*ROOMS, *VERBS, "dining", "living", "family"), PHRASES)


def test_the_probe_words_are_not_the_held_out_vocabulary() -> None:
    probes = {"bedchamber", "cookhouse", "wander", "pull", "vacate", "dinette", "can", "gallery", "zorble"}
    assert not probes & HELD_OUT.replacement_words()


def test_lexnames_is_wordnet_30s_list_of_45_files() -> None:
    lines = LEXNAMES_TEXT.splitlines()
    assert len(lines) == 45 and lines[0].split() == ["00", "adj.all", "3"] and lines[44].split() == ["44", "adj.ppl", "3"]
    assert lines[6].split() == ["06", "noun.artifact", "1"] and lines[38].split() == ["38", "verb.motion", "2"]


@needs_wordnet
def test_synonyms_and_hypernyms_are_placed_on_the_known_word(knowledge: Knowledge) -> None:
    assert knowledge.place("bedchamber").known == "bedroom"  # a lemma of bedroom.n.01
    assert knowledge.place("cookhouse").known == "kitchen"  # galley.n.04, a kind of kitchen
    assert knowledge.place("wander").known in ("walk", "go")  # a kind of travel
    assert knowledge.place("pull up").known in ("stop", "halt")  # a phrase, a kind of stopping


@needs_wordnet
def test_a_direction_is_not_read_as_a_verb_form(knowledge: Knowledge) -> None:
    """"left" is a known word as a direction: WordNet's base form of it (leave) must not make a
    verb of leaving land on the direction."""
    assert knowledge.place("vacate").known == "leave"


@needs_wordnet
def test_rare_senses_categories_and_ties_leave_a_word_unplaced(knowledge: Knowledge) -> None:
    assert knowledge.place("can") is None  # "can" is a toilet only in a rare sense
    assert knowledge.place("dinette") is None  # "room" is a category, and its kinds tie
    assert knowledge.place("gallery") is None  # a porch and a balcony, equally near
    assert knowledge.place("bedroom") is not None  # known words still resolve (to themselves)


@needs_wordnet
def test_candidates_are_spans_with_an_unknown_word_or_an_unseen_bigram(knowledge: Knowledge) -> None:
    assert knowledge.is_candidate(("bedchamber",))
    assert not knowledge.is_candidate(("kitchen",))
    assert not knowledge.is_candidate(("dining", "room"))  # a training bigram
    assert not knowledge.is_candidate(("zzzq",))  # not a WordNet lemma


@needs_wordnet
def test_the_lexicon_reads_with_knowledge_before_it_guesses_spellings() -> None:
    lexicon = Lexicon([*ROOMS, *VERBS, "the", "into", "and", "beside", "fridge"], PHRASES).with_general_knowledge()
    assert lexicon.knowledge is not None and "WordNet" in lexicon.knowledge_note
    reading = lexicon.read("Wander into the bedchamber and pull up beside the fridge, zorble.")
    assert reading.text == "go into the bedroom and stop beside the fridge, zorble."
    assert reading.unknown == ("zorble",)
    assert lexicon.read("walk into the kitchen and stop").text == "walk into the kitchen and stop"


def test_without_wordnet_the_lexicon_reads_as_before_and_says_why(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.setenv(WORDNET_ENV, str(tmp_path))
    folder, why = wordnet_folder()
    assert folder is None and WORDNET_ENV in why and "index.noun" in why
    write_lexicon(tmp_path, ["walk into the kitchen", "walk into the kitchen"], "two sentences")
    lexicon = load_lexicon(tmp_path)
    assert lexicon.knowledge is None and "no general knowledge" in lexicon.knowledge_note
    assert lexicon.phrases == {"walk into", "into the", "the kitchen"}
    assert lexicon.read("walk into the kitchin").text == "walk into the kitchen"


def test_an_old_lexicon_file_without_bigrams_still_loads(tmp_path: Path) -> None:
    (tmp_path / "lexicon.json").write_text('{"source": "old", "words": ["walk", "kitchen"]}\n')
    lexicon = load_lexicon(tmp_path, general_knowledge=False)
    assert lexicon.words == {"walk", "kitchen"} and lexicon.phrases == frozenset()
    (tmp_path / "lexicon.json").write_text('{"source": "bad", "words": ["walk"], "phrases": "walk in"}\n')
    with pytest.raises(ValueError, match="'phrases' must be a list of strings"):
        load_lexicon(tmp_path)


@needs_wordnet
def test_the_reading_is_the_same_in_every_process() -> None:
    """Python hashes strings differently in each process, and NLTK lists related synsets in an
    order that follows; equal scores must still go the same way (the robot, the card and the
    tests must read one instruction alike)."""
    import json
    import os
    import subprocess
    import sys

    known = [*ROOMS, *VERBS, "galley", "cookhouse", "scullery", "move", "travel", "proceed", "den", "lounge"]
    probes = ["pantry", "buttery", "larder", "caboose", "depart", "journey", "saunter", "lavatory", "washroom",
              "study", "parlor", "foyer", "vestibule", "attic", "cellar", "stall", "quit", "hurry"]
    probes = [p for p in probes if p not in HELD_OUT.replacement_words()]
    script = ("import json, sys; from crossmap_ros.model.knowledge import Knowledge; "
              "from crossmap_ros.model.wordnet import open_wordnet; "
              f"k = Knowledge(open_wordnet()[0], {known!r}, {list(PHRASES)!r}); "
              f"print(json.dumps([str(k.place(p)) for p in {probes!r}]))")
    outputs = {json.dumps(json.loads(subprocess.run(
        [sys.executable, "-c", script], env={**os.environ, "PYTHONHASHSEED": str(seed)},
        capture_output=True, text=True, check=True).stdout)) for seed in (1, 2, 3, 4)}
    assert len(outputs) == 1, outputs
