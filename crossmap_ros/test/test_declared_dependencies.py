"""Every third-party module the package imports is declared where a fresh machine installs from.

A module that arrives only as another package's dependency (scipy through sentence-transformers)
works here and breaks the day that package drops it; requirements/python.txt must name it."""

from __future__ import annotations

import ast
import importlib.metadata
import importlib.util
import os
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
PACKAGE = ROOT / "crossmap_ros" / "crossmap_ros"
REQUIREMENTS = ROOT / "requirements" / "python.txt"
OWN = {"crossmap_ros", "crossmap_interfaces"}
"""This repository's packages (crossmap_interfaces is built by scripts/setup.sh)."""
STOCK_JAZZY_ONLY = {"nav2_msgs", "tf2_ros"}
"""Imported only where a stock Jazzy install has them, behind a check that says so when missing
(nodes/waypoint_bridge.py, nodes/tf.py); the PyPI wheels of requirements/base.txt lack them."""


def _imported_modules() -> dict[str, str]:
    """Top-level module -> the first file that imports it (absolute imports only)."""
    found: dict[str, str] = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import)
                     else [node.module] if isinstance(node, ast.ImportFrom) and node.level == 0 and node.module
                     else [])
            for name in names:
                found.setdefault(name.split(".")[0], str(path.relative_to(ROOT)))
    return found


def _from_ros_install(module: str) -> bool:
    """Importable from a ROS install's prefix (/opt/ros/jazzy, a colcon workspace), where ROS
    Python packages carry no pip metadata."""
    spec = importlib.util.find_spec(module)
    origin = (spec.origin or "") if spec else ""
    prefixes = [p for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p] + ["/opt/ros/"]
    return bool(origin) and any(origin.startswith(p) for p in prefixes)


def _normalized(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def _declared() -> set[str]:
    names = set()
    for line in REQUIREMENTS.read_text().splitlines():
        line = line.split("#", 1)[0].strip()
        if line and not line.startswith("-"):
            names.add(_normalized(re.split(r"[<>=!~\[; ]", line, maxsplit=1)[0]))
    return names


def test_every_third_party_import_is_a_declared_requirement() -> None:
    distributions = importlib.metadata.packages_distributions()
    declared = _declared()
    missing = []
    for module, where in sorted(_imported_modules().items()):
        if module in sys.stdlib_module_names or module in OWN | STOCK_JAZZY_ONLY or module == "__future__":
            continue
        dists = {_normalized(d) for d in distributions.get(module, [])}
        if any(d.startswith("ros-") for d in dists) or (not dists and _from_ros_install(module)):
            continue  # a ROS package: the Jazzy wheels of requirements/base.txt or a Jazzy install
        if not dists & declared:
            missing.append(f"{module} (imported by {where}; distributions {sorted(dists) or 'none installed'})")
    assert not missing, f"not named in {REQUIREMENTS.relative_to(ROOT)}: " + "; ".join(missing)
