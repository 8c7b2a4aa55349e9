"""robot:= of the launch file and `crossmap demo --robot`: which nodes each mode starts, and the
checks made before any node starts."""

from __future__ import annotations

import importlib.util

import pytest

from crossmap_ros.nodes.launching import ROBOT_ARRIVAL_TIMEOUT_S, ROBOT_MODES, robot_nodes, robot_problems


def test_each_mode_starts_one_map_source_a_navigator_and_a_speaker() -> None:
    for robot in ROBOT_MODES:
        names = [name for name, _params in robot_nodes(robot)]
        assert names.count("navigator") == names.count("speaker") == 1
        assert sum(name in ("map_server", "graph_localizer") for name in names) == 1, (robot, names)
        assert names[0] in ("map_server", "graph_localizer")  # the map source starts first
    assert [name for name, _ in robot_nodes("waypoint")] == ["map_server", "navigator", "speaker"]
    sim = dict(robot_nodes("sim"))
    assert sim["waypoint_bridge"] == {"mode": "topic"} and "robot_sim" in sim
    assert sim["graph_localizer"] == {"initial_pose_at_start": True, "use_height": True}
    nav2 = dict(robot_nodes("nav2"))
    assert nav2["waypoint_bridge"] == {"mode": "nav2"} and "robot_sim" not in nav2


def test_the_navigator_waits_longer_than_the_bridge() -> None:
    """Where a bridge drives, the bridge's waypoint timeout must come first, so its reason is given."""
    from test_nodes_conventions import declared_defaults

    bridge_timeout = declared_defaults()["waypoint_bridge"]["waypoint_timeout_s"]
    for robot in ("sim", "nav2"):
        navigator = dict(robot_nodes(robot))["navigator"]
        assert navigator["arrival_timeout_s"] == ROBOT_ARRIVAL_TIMEOUT_S > bridge_timeout


def test_robot_problems() -> None:
    assert robot_problems("waypoint") == robot_problems("sim") == []
    (problem,) = robot_problems("turtle")
    assert problem == "robot:=turtle is not one of waypoint, sim, nav2"
    with pytest.raises(ValueError, match="not one of"):
        robot_nodes("turtle")
    if importlib.util.find_spec("nav2_msgs") is None:
        (problem,) = robot_problems("nav2")
        assert problem.startswith("robot:=nav2 needs the nav2_msgs package")
    else:
        assert robot_problems("nav2") == []
