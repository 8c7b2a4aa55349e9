"""Every declared parameter of every node is read-only or applied when set (follow_parameters), so
`ros2 param set` never reports a success without effect. Read from the node modules' source."""

from __future__ import annotations

import ast
from pathlib import Path

import crossmap_ros.nodes as nodes_package

NODES_DIR = Path(nodes_package.__file__).parent


def _rule_breakers(source: str) -> list[str]:
    tree = ast.parse(source)
    followed = {key.value for call in ast.walk(tree)
                if isinstance(call, ast.Call) and getattr(call.func, "id", None) == "follow_parameters"
                for key in call.args[1].keys if isinstance(key, ast.Constant)}
    broken = []
    for call in ast.walk(tree):
        if not (isinstance(call, ast.Call) and getattr(call.func, "id", None) == "declare" and len(call.args) >= 3):
            continue
        name = call.args[1].value if isinstance(call.args[1], ast.Constant) else ast.unparse(call.args[1])
        read_only = any(k.arg == "read_only" and isinstance(k.value, ast.Constant) and k.value.value for k in call.keywords)
        if not read_only and name not in followed:
            broken.append(name)
    return broken


def test_every_parameter_is_read_only_or_followed() -> None:
    checked = 0
    for module in sorted(NODES_DIR.glob("*.py")):
        source = module.read_text()
        if "declare(" not in source or module.name == "common.py":
            continue
        checked += 1
        assert _rule_breakers(source) == [], f"{module.name}: neither read-only nor in follow_parameters"
    assert checked >= 8  # map_server, topo_map, navigator, speaker, graph_localizer, bridge, sim, goal_guard


def test_the_rule_check_sees_a_breaker() -> None:
    source = 'declare(self, "a", 1, "x")\ndeclare(self, "b", 1, "y", read_only=True)\n' \
             'declare(self, "c", 1, "z")\nfollow_parameters(self, {"c": print})\n'
    assert _rule_breakers(source) == ["a"]
