"""`crossmap bench [NAME [ARGS ...]]`: run one of the benchmarks in the source tree's bench/ folder.

  crossmap bench                                   list them, with the first line of each one's docstring
  crossmap bench model --configs small --json      bench/bench_model.py --configs small --json
  crossmap bench reliability --help                the benchmark's own options

NAME is a script of bench/ without `.py` and without its `bench_` prefix; ARGS go to it unchanged.
It runs with this interpreter, in the current directory (relative paths in ARGS mean what they
say), and its exit code is this command's. The benchmarks are not part of the installed package:
they need a source checkout, and an install without one says so.
"""

from __future__ import annotations

import argparse
import ast
import subprocess
import sys
from pathlib import Path

BENCH_DIR = Path(__file__).resolve().parents[3] / "bench"  # commands/ -> package -> crossmap_ros/ -> repository


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("bench", help="run a benchmark of the source tree's bench/ folder",
                                   description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("name", nargs="?", help="benchmark to run (none: list them)")
    parser.add_argument("args", nargs=argparse.REMAINDER, help="arguments of the benchmark")
    parser.set_defaults(func=run)


def benchmarks(folder: Path) -> dict[str, Path]:
    """Benchmark name -> script, for every bench/*.py (FileNotFoundError when there is no bench/)."""
    if not folder.is_dir():
        raise FileNotFoundError(
            f"no bench/ folder at {folder}: the benchmarks are not installed with the package; run "
            "crossmap bench from a source checkout (git clone, then scripts/setup.sh)")
    return {script.stem.removeprefix("bench_"): script for script in sorted(folder.glob("*.py"))}


def run(args: argparse.Namespace) -> int:
    scripts = benchmarks(BENCH_DIR)
    if args.name is None:
        for name, script in scripts.items():
            print(f"{name:24s} {_summary(script)}")
        return 0
    if args.name not in scripts:
        raise ValueError(f"no benchmark {args.name!r} in {BENCH_DIR} (have: {', '.join(scripts)})")
    process = subprocess.Popen([sys.executable, str(scripts[args.name]), *args.args])
    try:
        code = process.wait()
    except KeyboardInterrupt:  # the benchmark got the same SIGINT: let it end its own way
        code = process.wait()
    return code if code >= 0 else 128 - code  # killed by signal N: 128 + N, as a shell reports it


def _summary(script: Path) -> str:
    """The first line of a script's docstring, read without importing it (benchmarks import torch)."""
    docstring = ast.get_docstring(ast.parse(script.read_text())) or ""
    return docstring.splitlines()[0] if docstring else ""
