"""`crossmap describe`: not built yet (see the open issues)."""

from __future__ import annotations

import argparse


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("describe", help="(describe: not available yet)")
    parser.set_defaults(func=_unavailable)


def _unavailable(args: argparse.Namespace) -> int:
    raise NotImplementedError("crossmap describe is not implemented yet")
