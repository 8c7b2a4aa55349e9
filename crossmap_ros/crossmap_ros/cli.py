"""The `crossmap` command: one entry point for worlds, training, evaluation and the demo."""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from crossmap_ros import __version__
from crossmap_ros.commands import VERBS


def build_parser() -> argparse.ArgumentParser:
    """Build the parser; each verb's module adds its own sub-parser."""
    parser = argparse.ArgumentParser(
        prog="crossmap",
        description="CrossMap Transformer navigation: worlds, training, evaluation, demo.",
    )
    parser.add_argument("--version", action="version", version=f"crossmap {__version__}")
    subparsers = parser.add_subparsers(dest="verb", metavar="VERB")
    for verb in VERBS:
        module = importlib.import_module(f"crossmap_ros.commands.{verb}")
        module.register(subparsers)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Parse arguments and run the chosen verb; errors of the user's making exit 2 with a message."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.verb is None:
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except (ValueError, OSError, KeyError) as error:  # OSError: unreadable inputs, full disks ...
        print(f"crossmap {args.verb}: error: {error}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
