"""Instruction text hygiene, torch-free so the nodes can check a goal before accepting it.

The tokenizer silently drops control and zero-width characters, so text made only of them passed
an emptiness check and failed later (after pre-empting a running goal), and a NUL between two
words glued them together (ROS strings, being C strings, cut at it instead). One rule for every
entry point: control characters (Unicode Cc: NUL, escapes, DEL ...) other than whitespace
separate words; format, surrogate, private-use and unassigned characters (Cf, Cs, Co, Cn: the
zero-width space and joiners, BOM, bidi marks ...) are removed; runs of whitespace become one
space.
"""

from __future__ import annotations

import re
import unicodedata


def _clean_char(char: str) -> str:
    category = unicodedata.category(char)
    if category == "Cc":
        return " "
    return "" if category.startswith("C") else char


def clean_instruction(text: str) -> str:
    """`text` as the model reads it; "" when nothing readable is left (the caller rejects it)."""
    if not isinstance(text, str):
        raise TypeError(f"an instruction is text, got {type(text).__name__}")
    return " ".join("".join(_clean_char(c) for c in text).split())


_SPACED_JOINERS = re.compile(r"(?<=\w) ([-']) (?=\w)")
_SENTENCE_START = re.compile(r"(^|[.!?]\s+)([a-z])")


def readable_instruction(text: str) -> str:
    """A decoded instruction as a person writes it: the uncased tokenizer's "u - turn" and
    "don ' t" joined again ("u-turn", "don't") and every sentence started with a capital."""
    text = _SPACED_JOINERS.sub(r"\1", " ".join(text.split()))
    return _SENTENCE_START.sub(lambda m: m.group(1) + m.group(2).upper(), text)
