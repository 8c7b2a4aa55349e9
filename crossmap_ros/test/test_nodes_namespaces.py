"""Two robots in one ROS domain: `-r __ns:=/robotN` moves every name, so neither sees the other.

Each robot is one `bringup` process (map server, navigator, speaker) in its own namespace; the
RViz config's relative topics must exist under each namespace.
"""

from __future__ import annotations

import uuid
from pathlib import Path

import pytest
import yaml

pytest.importorskip("rclpy")

from test_nodes_support import (  # noqa: E402,F401  (fixtures are used by name)
    SCAN,
    nodes,
    tiny_world,
    write_checkpoint,
    write_speaker_checkpoint,
)

from crossmap_interfaces.action import FollowInstruction  # noqa: E402

ROBOTS = ("/robot1", "/robot2")
RVIZ = Path(__file__).resolve().parents[1] / "config" / "crossmap.rviz"
# What a global (un-namespaced) name of ours would look like; none may exist.
GLOBAL_NAMES = ("/panorama", "/next_waypoint", "/nav_instruction", "/diagnostics", "/describe_path",
                "/topo_map_server/pose", "/navigator/path")


@pytest.fixture(scope="module")
def robots(nodes, tiny_world, tmp_path_factory):
    from crossmap_ros.nodes.client import CrossMapClient

    cmt = write_checkpoint(tmp_path_factory.mktemp("cmt") / "walk")
    write_speaker_checkpoint(cmt)
    params = {"world": str(tiny_world), "checkpoint": str(cmt), "scan": SCAN, "start_node": "a", "max_steps": 3}
    for namespace in ROBOTS:
        nodes.start("bringup", params, namespace=namespace)
    clients = {ns: CrossMapClient(f"client{ns.replace('/', '_')}", namespace=ns) for ns in ROBOTS}
    try:
        for client in clients.values():
            client.wait_until_ready(timeout_s=120)
        yield clients
    finally:
        for client in clients.values():
            client.close()


def _rviz_topics() -> list[str]:
    displays = yaml.safe_load(RVIZ.read_text())["Visualization Manager"]["Displays"]
    return [display["Topic"]["Value"] for display in displays if "Topic" in display]


def test_goal_of_one_robot_is_not_seen_by_the_other(robots) -> None:
    one, two = robots["/robot1"], robots["/robot2"]
    assert one.reset_robot("a", SCAN).success and two.reset_robot("a", SCAN).success
    two_waypoints, two_paths = len(two.waypoints), len(two.paths)
    one_waypoints = len(one.waypoints)
    handle = one.send_goal("walk down the corridor")
    assert handle.accepted
    result = one.result(handle, timeout_s=60)
    assert result.reason == FollowInstruction.Result.REASON_STEP_LIMIT and len(result.path) == 4, result.message
    goal_id = str(uuid.UUID(bytes=bytes(handle.goal_id.uuid)))  # the full UUID, on every waypoint
    # the result can arrive before the last waypoint message reaches this subscriber
    assert one.wait_for(lambda: len(one.waypoints) >= one_waypoints + 3)
    assert [w.goal_id for w in one.waypoints[one_waypoints:]] == [goal_id] * 3
    assert one.wait_for(lambda: one.paths and one.paths[-1].goal_id == goal_id)
    assert len(two.waypoints) == two_waypoints and len(two.paths) == two_paths
    assert two.adjacent_edges("").node_id == "a"  # robot2 never moved
    assert one.adjacent_edges("").node_id == result.path[-1]


def test_every_name_is_under_its_namespace(robots) -> None:
    client = robots["/robot1"]
    topics = {name for name, _types in client.node.get_topic_names_and_types()}
    services = {name for name, _types in client.node.get_service_names_and_types()}
    for namespace in ROBOTS:
        expected = {f"{namespace}/{name}" for name in ("panorama", "next_waypoint", "nav_instruction",
                                                       "diagnostics", "navigator/path")}
        assert expected <= topics, sorted(topics)
        assert f"{namespace}/describe_path" in services
        assert f"{namespace}/topo_map_server/get_adjacent_edges" in services
        assert {f"{namespace}/{topic}" for topic in _rviz_topics()} <= topics  # what RViz shows exists
    assert not set(GLOBAL_NAMES) & (topics | services)
