"""The shape of train/: it never imports the CLI (torchrun enters through commands/), each extra
training phase is a subpackage, and the CLI parsers stay torch-free (`crossmap train --help` is fast)."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import crossmap_ros

PACKAGE = Path(crossmap_ros.__file__).parent
TRAIN = PACKAGE / "train"


def _imports(path: Path) -> set[str]:
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module:
            names.add(node.module)
    return names


def test_train_never_imports_the_cli() -> None:
    offenders = {str(p.relative_to(PACKAGE)): sorted(m for m in _imports(p) if m.startswith("crossmap_ros.commands")
                                                     or m == "crossmap_ros.cli")
                 for p in TRAIN.rglob("*.py")}
    assert {p: m for p, m in offenders.items() if m} == {}
    assert not (TRAIN / "__main__.py").exists(), "torchrun enters through crossmap_ros.commands.train"


def test_phases_are_subpackages_and_their_clis_live_in_commands() -> None:
    for phase, modules in (("dbt", ("run", "config", "data")), ("speaker", ("run", "config", "training"))):
        assert all((TRAIN / phase / f"{m}.py").is_file() for m in ("__init__", *modules)), phase
        assert (PACKAGE / "commands" / f"train_{phase}.py").is_file()
    assert not list(TRAIN.glob("*_cli.py"))


def test_train_parser_does_not_import_torch() -> None:
    code = ("import sys, crossmap_ros.commands.train as t, argparse; t.add_arguments(argparse.ArgumentParser()); "
            "print('torch' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         cwd=PACKAGE.parent)
    assert out.stdout.strip() == "False", out.stderr
