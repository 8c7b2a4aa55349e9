"""Instruction hygiene (issue 16, item 6): control/zero-width-only text is empty, NUL separates."""

from __future__ import annotations

import subprocess
import sys

import pytest

from crossmap_ros.model.instruction_text import clean_instruction


@pytest.mark.parametrize(("text", "clean"), [
    ("go left\x00then right", "go left then right"),  # NUL separates words, cuts nothing
    ("walk\u200b ahead\ufeff", "walk ahead"),  # zero-width space, BOM
    ("turn\u200dleft", "turnleft"),  # zero-width joiner: removed, as MiniLM's tokenizer does
    ("  stop\t at\r\nthe sink\x1b[0m ", "stop at the sink [0m"),
    ("\u200b\u200c\u200d\u2060\ufeff", ""),
    ("\x00\x01\x7f", ""),
    ("Gehe zur Küche", "Gehe zur Küche"),
])
def test_clean_instruction(text: str, clean: str) -> None:
    assert clean_instruction(text) == clean


def test_clean_instruction_is_torch_free() -> None:
    code = ("import sys; from crossmap_ros.model.instruction_text import clean_instruction; "
            "assert 'torch' not in sys.modules, 'torch imported'")
    subprocess.run([sys.executable, "-c", code], check=True)


def test_tokenizer_applies_the_same_rule() -> None:
    from crossmap_ros.model.language import InstructionTokenizer, clean_instruction as exported

    assert exported is clean_instruction
    tok = InstructionTokenizer()
    assert tok.encode("go\x00left").input_ids.tolist() == tok.encode("go left").input_ids.tolist()
    for text in ("\u200b\u200b", "\x01\x02\u200d"):
        with pytest.raises(ValueError, match="instruction 0 is empty once control and zero-width characters are removed"):
            tok.encode(text)


def test_decoded_instructions_read_as_a_person_writes_them() -> None:
    from crossmap_ros.model.instruction_text import readable_instruction

    decoded = "make a u - turn and go into the entryway. go into the porch. don ' t stop at the walk - in closet"
    assert readable_instruction(decoded) == ("Make a u-turn and go into the entryway. Go into the porch. "
                                            "Don't stop at the walk-in closet")
    assert readable_instruction("turn left ! stop  here?  wait") == "Turn left ! Stop here? Wait"
    assert readable_instruction("a - b") == "A-b" and readable_instruction("") == ""
