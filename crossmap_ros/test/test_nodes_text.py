"""The navigator's instruction bound and log cutting (nodes/text.py): plain functions, no ROS."""

from __future__ import annotations

import pytest

from crossmap_ros.nodes.text import (
    LOG_CHARS, MAX_ID_CHARS, MAX_INSTRUCTION_CHARS, MESSAGE_CHARS, cut, for_log, id_problem, read_instruction,
)


@pytest.mark.parametrize("text", ["", "   ", "\t\n", "\u200b\u200c\u200d\ufeff", "\x01\x02\x7f", "\u2060 \x1b"])
def test_invisible_instructions_are_empty(text: str) -> None:
    assert read_instruction(text) == ""


def test_cleaning_keeps_the_words() -> None:
    assert read_instruction("  go\tto the\u200b kitchen\x07 now \n") == "go to the kitchen now"
    assert read_instruction("gehe zur Küche, bitte") == "gehe zur Küche, bitte"


def test_a_huge_instruction_is_cut_far_past_what_the_model_reads(monkeypatch: pytest.MonkeyPatch) -> None:
    cleaned = read_instruction("walk past the sofa " * 55_000)
    assert len(cleaned) <= MAX_INSTRUCTION_CHARS and cleaned.startswith("walk past the sofa walk")
    # The cost bound: the cleaning never reads more than 2 x MAX_INSTRUCTION_CHARS of a megabyte
    # instruction (leading whitespace aside), whatever its length.
    from crossmap_ros.nodes import text

    seen: list[int] = []
    real = text.clean_instruction
    monkeypatch.setattr(text, "clean_instruction", lambda value: seen.append(len(value)) or real(value))
    assert read_instruction(" " * 10 + "go " * 1_000_000) == read_instruction("go " * 3000)
    assert seen and max(seen) <= 2 * MAX_INSTRUCTION_CHARS


def test_log_text_is_cut_and_says_how_long_it_was() -> None:
    assert for_log("short") == "'short'"
    line = for_log("x" * 1_000_000)
    assert len(line) < LOG_CHARS + 40 and line.endswith("(1000000 characters)")


def test_messages_are_cut_and_ids_bounded() -> None:
    assert cut("short") == "short"
    assert len(cut("m" * 1_000_000)) < MESSAGE_CHARS + 40 and cut("m" * 1_000_000).endswith("(1000000 characters)")
    assert id_problem("a" * MAX_ID_CHARS, "node_id") == ""
    assert id_problem("", "node_id") == "empty node_id"
    assert id_problem("a" * 2_000_000, "goal id") == f"goal id of 2000000 characters (at most {MAX_ID_CHARS})"
