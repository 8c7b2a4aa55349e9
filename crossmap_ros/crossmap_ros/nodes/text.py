"""Outside text as the navigator takes it (bounded) and as its logs show it (cut).

No rclpy here: plain string rules, testable on their own.
"""

from __future__ import annotations

from crossmap_ros.model.instruction_text import clean_instruction

MAX_INSTRUCTION_CHARS = 4096  # far past the 40 subwords the model reads, so nothing it uses is lost
LOG_CHARS = 200  # the most of any outside text a log line or a diagnostics value shows


def read_instruction(text: str) -> str:
    """The instruction the navigator follows; "" means refuse it as empty.

    Cleaned by the model's rule (model/instruction_text.py: control characters separate words,
    zero-width ones vanish, whitespace collapses), reading at most 2 x MAX_INSTRUCTION_CHARS after
    leading whitespace and keeping MAX_INSTRUCTION_CHARS: the model reads its first 40 subwords
    only, and a megabyte instruction must not cost a second in every callback. (A NUL cannot
    arrive: a ROS string ends at NUL on the sender's side; CrossMapClient refuses one.)
    """
    return clean_instruction(text.lstrip()[: 2 * MAX_INSTRUCTION_CHARS])[:MAX_INSTRUCTION_CHARS]


def for_log(text: str, limit: int = LOG_CHARS) -> str:
    """`text` as a log shows it: repr-quoted, cut to `limit` characters with the full length said."""
    if len(text) <= limit:
        return repr(text)
    return f"{text[:limit]!r}... ({len(text)} characters)"
