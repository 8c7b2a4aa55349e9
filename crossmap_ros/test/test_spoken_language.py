"""Spoken-language rewrites, the robustness splits and training augmentation (world/spoken.py,
world/robustness.py, train/augment.py): deterministic, honest (held-out words), scored by `crossmap eval`."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest
import torch

from crossmap_ros.cli import main
from crossmap_ros.eval.text_metrics import tokenize
from crossmap_ros.model.language import InstructionTokenizer
from crossmap_ros.train.augment import AugmentedDataset, augment_dataset, augment_text, for_update
from crossmap_ros.train.data import InstructionDataset
from crossmap_ros.world.procedural import generate_world
from crossmap_ros.world.procedural.instructions import ROOM_WORDS
from crossmap_ros.world.r2r import load_r2r
from crossmap_ros.world.robustness import rewritten_episodes, write_robustness_world
from crossmap_ros.world.spoken import AUGMENT, HELD_OUT, REWRITES, asr, polite, rewrite, synonyms
from crossmap_ros.world.world import World

KW = dict(seed=5, houses=4, paths_per_house=20, val_seen_per_house=3, progress=False)
TEXT = "Walk out of the bedroom and make a left turn. Go up the stairs, then come to a stop by the sink in the kitchen."


@pytest.fixture(scope="module")
def world_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("world")
    generate_world(root, **KW)
    return root


@pytest.fixture(scope="module")
def template_text(world_dir: Path) -> str:
    """Every instruction the generator wrote for the world, tokenised, space-padded for phrase search."""
    texts = [t for split in ("train", "val_seen", "val_unseen") for ep in World.load(world_dir).split(split)
             for t in ep.instructions]
    return " " + " ".join(tokenize(t) for t in texts) + " "


def _new_words(vocabulary, template_text: str) -> set[str]:
    return {w for w in vocabulary.replacement_words() if f" {tokenize(w)} " not in template_text}


def test_asr_is_lower_case_without_punctuation() -> None:
    assert asr("Walk out, then STOP by the T.V.!  Don't turn.") == "walk out then stop by the t v don't turn"


def test_polite_wraps_the_request_with_the_vocabulary_phrases() -> None:
    text = polite(TEXT, HELD_OUT, np.random.default_rng(0))
    assert any(text.startswith(o + " walk out of the bedroom") for o in HELD_OUT.openers)
    assert any(text.endswith(f", {c}.") for c in HELD_OUT.closers)


def test_synonyms_leave_no_template_room_name_and_are_deterministic() -> None:
    out = synonyms(TEXT, HELD_OUT, np.random.default_rng(1))
    names = sorted((n for names in ROOM_WORDS.values() for n in names), key=len, reverse=True)
    assert not re.search(r"\b(" + "|".join(map(re.escape, names)) + r")\b", out, re.IGNORECASE), out
    assert "swing left" in out and "come to rest" in out and out.startswith("Stroll out of the")
    assert out == synonyms(TEXT, HELD_OUT, np.random.default_rng(1))
    assert synonyms(TEXT, HELD_OUT, np.random.default_rng(1), rate=0.0) == TEXT


def test_synonyms_can_replace_one_kind_of_word_only() -> None:
    """`only` (bench/robustness_breakdown.py's room / verb / stop-phrase copies) leaves every other
    template phrase as it was."""
    rooms = {n for names in ROOM_WORDS.values() for n in names}
    out = synonyms(TEXT, HELD_OUT, np.random.default_rng(1), only=rooms)
    assert out != TEXT and out.startswith("Walk out of the") and "make a left turn" in out.lower()
    assert synonyms(TEXT, HELD_OUT, np.random.default_rng(1), only=set()) == TEXT
    assert rewrite("synonyms", TEXT, HELD_OUT, np.random.default_rng(1), only=rooms) == out


def test_every_replacement_is_absent_from_the_templates(template_text: str) -> None:
    """No replacement phrase of either vocabulary occurs in the generator's own instructions."""
    for vocabulary in (HELD_OUT, AUGMENT):
        for options in vocabulary.table.values():
            for phrase in options:
                assert f" {tokenize(phrase)} " not in template_text, (vocabulary.name, phrase)


def test_held_out_and_augment_vocabularies_share_no_new_word(template_text: str) -> None:
    """Augmentation never teaches a word the robustness evaluation then tests."""
    held, augment = _new_words(HELD_OUT, template_text), _new_words(AUGMENT, template_text)
    assert held and augment
    assert not held & augment, held & augment


def test_no_augment_phrase_is_a_held_out_phrase_spelled_apart() -> None:
    """"wash room" (augmentation, for the laundry room) taught the spelling of "washroom" (held out,
    for the bathroom) and a conflicting room for it: no phrase of one vocabulary may equal one of
    the other once spaces and hyphens are dropped."""
    def joined(vocabulary) -> set[str]:
        return {re.sub(r"[\s-]", "", phrase.lower()) for options in vocabulary.table.values() for phrase in options}

    assert not joined(HELD_OUT) & joined(AUGMENT), joined(HELD_OUT) & joined(AUGMENT)


def test_rewritten_episodes_keep_paths_and_change_only_words(world_dir: Path) -> None:
    episodes = World.load(world_dir).split("val_unseen")
    for kind in REWRITES:
        copies = rewritten_episodes(episodes, kind)
        assert [(c.path_id, c.scan, c.path, c.heading) for c in copies] == \
               [(e.path_id, e.scan, e.path, e.heading) for e in episodes]
        assert all(len(c.instructions) == len(e.instructions) for c, e in zip(copies, episodes))
        assert copies[0].instructions != episodes[0].instructions
        assert [c.instructions for c in copies] == [c.instructions for c in rewritten_episodes(episodes, kind)]
    with pytest.raises(ValueError, match="unknown rewrite"):
        rewrite("shout", TEXT, HELD_OUT, np.random.default_rng(0))


def test_robustness_command_writes_splits_that_crossmap_eval_scores(world_dir: Path, tmp_path: Path) -> None:
    out = tmp_path / "robust"
    assert main(["world", "robustness", "--world", str(world_dir), "--out", str(out)]) == 0
    world = World.load(out)
    for kind in REWRITES:
        assert len(world.split(f"val_unseen_{kind}")) == len(world.split("val_unseen"))
    assert main(["eval", "--agent", "shortest", "--world", str(out), "--split", "val_unseen_spoken",
                 "--out", str(tmp_path / "traj.json")]) == 0
    assert json.loads((tmp_path / "traj.metrics.json").read_text())["aggregate"]["SR"] == 1.0
    again = write_robustness_world(world_dir, out)  # rerun over the same folder: same files
    assert load_r2r(again["val_unseen_asr"])[0].instructions == world.split("val_unseen_asr")[0].instructions


def test_augmentation_is_deterministic_and_uses_only_its_own_words(world_dir: Path, template_text: str) -> None:
    tokenizer = InstructionTokenizer()
    base = InstructionDataset.build(World.load(world_dir).split("train"), tokenizer)
    assert augment_dataset(base, tokenizer, 0.0) is base
    assert augment_dataset(base, tokenizer, 0.5, ablation="no_language") is base
    assert for_update(base, 3) is base
    data = augment_dataset(base, tokenizer, 0.5, seed=1)
    assert isinstance(data, AugmentedDataset)
    rows = np.arange(64)
    ids, mask = for_update(data, 7).text(rows, torch.device("cpu"))
    again, _ = data.at(7).text(rows, torch.device("cpu"))
    assert torch.equal(ids, again)  # same (seed, update, row): same words (resume, DDP)
    other, _ = data.at(8).text(rows, torch.device("cpu"))
    assert not torch.equal(ids, other)
    changed = (ids != torch.from_numpy(base.input_ids[rows])).any(1).float().mean().item()
    assert 0.25 < changed < 0.75
    assert mask.sum(1).min() >= 3
    held_only = _new_words(HELD_OUT, template_text)
    rng = np.random.default_rng(0)
    for item in base.items[:200]:
        words = set(tokenize(augment_text(item.instruction, rng)).split())
        assert not words & held_only
    with pytest.raises(ValueError, match="probability"):
        augment_dataset(base, tokenizer, 1.5)


def test_training_runs_with_language_augmentation(world_dir: Path, tmp_path: Path) -> None:
    out = tmp_path / "run"
    assert main(["train", "--world", str(world_dir), "--config", "tiny", "--updates", "4", "--language-augment", "0.5",
                 "--out", str(out), "--no-progress"]) == 0
    assert json.loads((out / "run.json").read_text())["train_config"]["language_augment"] == 0.5
    assert (out / "best" / "model.safetensors").is_file()
