"""Outside text as the nodes take it (bounded) and as their logs show it (cut).

Every string that arrives from the graph (instructions, node, goal and scan ids, another node's
messages) is bounded where it is taken and cut where it is logged or answered, so that a
megabyte id costs neither memory nor a megabyte log line. No rclpy here: plain string rules,
testable on their own.
"""

from __future__ import annotations

from crossmap_ros.model.instruction_text import clean_instruction

MAX_INSTRUCTION_CHARS = 4096  # far past what a model reads (its contract's max_tokens: 42 or 64 here)
LOG_CHARS = 200  # the most of any outside text a log line or a diagnostics value shows
MAX_ID_CHARS = 256  # node, goal and scan ids: Matterport's are 32 characters, a UUID 36
MAX_PATH_NODES = 1000  # nodes of one path a describe request may name
MESSAGE_CHARS = 1000  # the most of an error message (possibly quoting outside text) a node answers with


def read_instruction(text: str) -> str:
    """The instruction the navigator follows; "" means refuse it as empty.

    Cleaned by the model's rule (model/instruction_text.py: control characters separate words,
    zero-width ones vanish, whitespace collapses), reading at most 2 x MAX_INSTRUCTION_CHARS after
    leading whitespace and keeping MAX_INSTRUCTION_CHARS: the model reads the first max_tokens - 2
    subwords only (its contract, model/contract.py), and a megabyte instruction must not cost a second in every callback. (A NUL cannot
    arrive: a ROS string ends at NUL on the sender's side; CrossMapClient refuses one.)
    """
    return clean_instruction(text.lstrip()[: 2 * MAX_INSTRUCTION_CHARS])[:MAX_INSTRUCTION_CHARS]


def for_log(text: str, limit: int = LOG_CHARS) -> str:
    """`text` as a log shows it: repr-quoted, cut to `limit` characters with the full length said."""
    if len(text) <= limit:
        return repr(text)
    return f"{text[:limit]!r}... ({len(text)} characters)"


def cut(text: str, limit: int = MESSAGE_CHARS) -> str:
    """`text` (a message) cut to `limit` characters, saying how long it was."""
    if len(text) <= limit:
        return text
    return f"{text[:limit]}... ({len(text)} characters)"


def id_problem(value: str, what: str) -> str:
    """Why an outside id is refused ("" when it is fine): empty or longer than MAX_ID_CHARS."""
    if not value:
        return f"empty {what}"
    if len(value) > MAX_ID_CHARS:
        return f"{what} of {len(value)} characters (at most {MAX_ID_CHARS})"
    return ""
