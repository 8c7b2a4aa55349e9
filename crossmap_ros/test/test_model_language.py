"""MiniLM tokenizer (42 tokens with CLS/SEP, truncation flag, empty input) and embedding loader."""

from __future__ import annotations

import pytest
import torch

from crossmap_ros.model.language import (
    InstructionTokenizer,
    SubwordEmbedding,
    load_minilm_embeddings,
)


@pytest.fixture(scope="module")
def tok() -> InstructionTokenizer:
    return InstructionTokenizer()


def test_short_instruction_is_padded(tok: InstructionTokenizer) -> None:
    enc = tok.encode("Walk out of the bathroom and wait on the stairs.")
    assert enc.input_ids.shape == (1, 42) and enc.input_ids.dtype == torch.long
    assert enc.attention_mask.dtype == torch.bool
    n = enc.num_tokens[0]
    assert enc.input_ids[0, 0] == tok.cls_id and enc.input_ids[0, n - 1] == tok.sep_id
    assert (enc.input_ids[0, n:] == tok.pad_id).all() and not enc.attention_mask[0, n:].any()
    assert enc.truncated == [False]
    assert tok.decode(enc.input_ids[0]) == "walk out of the bathroom and wait on the stairs."


def test_long_instruction_truncates_at_42(tok: InstructionTokenizer) -> None:
    text = " ".join(["turn left and go down the hallway"] * 10)
    enc = tok.encode([text, "stop"])
    assert enc.truncated == [True, False]
    assert enc.num_tokens[0] == 42
    assert enc.input_ids[0, 0] == tok.cls_id and enc.input_ids[0, 41] == tok.sep_id


@pytest.mark.parametrize("bad", ["", "   \n\t"])
def test_empty_instruction_raises(tok: InstructionTokenizer, bad: str) -> None:
    with pytest.raises(ValueError, match="empty"):
        tok.encode(bad)


def test_minilm_embeddings_initialise_and_project() -> None:
    w = load_minilm_embeddings()
    assert tuple(w["word"].shape) == (30522, 384)
    emb = SubwordEmbedding(30522, 384, 128, 42, 0.0, pretrained=True, freeze=True)
    assert torch.equal(emb.word.weight, w["word"]) and not emb.word.weight.requires_grad
    assert emb(torch.tensor([[101, 2000, 102]])).shape == (1, 3, 128)


@pytest.mark.parametrize("invisible", ["\ufe0f\ufe0e", "\u0300\u034f", "\u180b\u17b4", "\u3164", "\u115f\uffa0",
                                       "\u2800 \u2800", "\u0300 \u3164"])
def test_an_instruction_of_invisible_characters_has_no_words(tok: InstructionTokenizer, invisible: str) -> None:
    """Nonspacing marks vanish in the tokenizer and invisible letters become [UNK] alone: refused."""
    with pytest.raises(ValueError, match="no word the tokenizer can read"):
        tok.subwords(invisible)
    with pytest.raises(ValueError, match="instruction 0 has no word"):
        tok.encode(invisible)


def test_invisible_characters_beside_words_are_accepted(tok: InstructionTokenizer) -> None:
    ids = tok.subwords("go to the kitchen \u3164\u0300")
    assert tok.decode(ids) == "go to the kitchen" and ids[-1] == tok._tok.unk_token_id


def test_a_long_instruction_logs_no_transformers_length_warning() -> None:
    """A 100 kB instruction: truncated to the model's width as before, and no transformers warning
    that its ids exceed MiniLM's 512 positions (the MiniLM encoder never runs). A fresh process:
    transformers says it once per tokenizer, and this one may have said it already."""
    import subprocess
    import sys

    code = (
        "from crossmap_ros.model.language import InstructionTokenizer\n"
        "tok = InstructionTokenizer(64)\n"
        "text = 'walk past the sofa and stop at the kitchen table ' * 2100\n"
        "assert len(text) >= 100_000\n"
        "print(len(tok.subwords(text)), tok.encode(text).truncated, tok.encode(text).num_tokens)\n"
    )
    result = subprocess.run([sys.executable, "-P", "-c", code], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    assert result.stdout.split() == ["21000", "[True]", "[64]"], result.stdout
    assert "Token indices sequence length" not in result.stderr, result.stderr
    assert "maximum sequence length" not in result.stderr, result.stderr


@pytest.mark.parametrize("text", ["Walk out of the BATHROOM, and wait on the stairs!", "café naïve Zürich 東京",
                                  "go to the kitchen \u3164\u0300", "turn\tleft\n\nthen   right... (ok?)"])
def test_subwords_are_the_tokenizers_own_ids(tok: InstructionTokenizer, text: str) -> None:
    from crossmap_ros.model.instruction_text import clean_instruction

    assert tok.subwords(text) == tok._tok.encode(clean_instruction(text), add_special_tokens=False)
