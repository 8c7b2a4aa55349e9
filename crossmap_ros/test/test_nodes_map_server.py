"""topo_map_server as a real process: edges, panoramas, waypoints, reset, markers, pose, driven path."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

pytest.importorskip("rclpy")

from test_nodes_support import (  # noqa: E402,F401  (fixtures are used by name)
    FEATURE_DIM,
    OTHER_SCAN,
    SCAN,
    client,
    nodes,
    tiny_world,
    wait_until,
)

from crossmap_ros.world.world import World  # noqa: E402


@pytest.fixture(scope="module")
def map_server(nodes, tiny_world, client):
    process = nodes.start("map_server", {"world": str(tiny_world), "scan": SCAN, "start_node": "a"})
    assert client.reset_robot("a", SCAN).success, process.log_text()
    return process


def _last_panorama(client):
    return client.panoramas[-1] if client.panoramas else None


def test_edges_of_a_node_and_of_the_robot_node(map_server, client) -> None:
    response = client.adjacent_edges("b")
    assert response.success and response.node_id == "b"
    by_target = {edge.target_id: edge for edge in response.edges}
    assert set(by_target) == {"a", "c", "e"}
    east = by_target["e"]
    assert math.isclose(east.yaw, 0.0, abs_tol=1e-6)  # REP 103: +x is yaw 0
    assert math.isclose(by_target["c"].yaw, math.pi / 2, abs_tol=1e-6)  # +y is yaw pi/2
    assert math.isclose(east.distance, 2.0) and east.target_position.x == 2.0
    assert (response.position.x, response.position.y) == (0.0, 2.0)
    assert client.adjacent_edges("").node_id == "a"


def test_unknown_node_is_an_error_not_a_crash(map_server, client) -> None:
    response = client.adjacent_edges("nowhere")
    assert not response.success and "unknown node 'nowhere'" in response.message
    assert client.adjacent_edges("a").success  # still serving


def test_panorama_on_reset_and_on_arrival(map_server, client, tiny_world) -> None:
    features = World.load(tiny_world).features
    assert client.wait_for(lambda: _last_panorama(client) is not None and _last_panorama(client).node_id == "a")
    pano = _last_panorama(client)
    assert (pano.num_views, pano.feature_dim) == (36, FEATURE_DIM)
    np.testing.assert_array_equal(np.asarray(pano.features).reshape(36, -1), features.get(SCAN, "a"))
    client.publish_waypoint("b")
    assert client.wait_for(lambda: _last_panorama(client).node_id == "b")
    assert math.isclose(_last_panorama(client).robot_yaw, math.pi / 2, abs_tol=1e-6)  # drove along +y
    assert client.adjacent_edges("").node_id == "b"


def test_invalid_waypoints_are_rejected_with_a_reason(map_server, client) -> None:
    assert client.reset_robot("a", SCAN).success
    for target, reason in (("d", "not adjacent"), ("zzz", "unknown node")):
        client.publish_waypoint(target)
        assert wait_until(lambda: reason in map_server.log_text()), map_server.log_text()
    assert client.adjacent_edges("").node_id == "a"  # robot did not move, server alive


def test_reset_switches_scan_and_rejects_unknown_places(map_server, client) -> None:
    response = client.reset_robot("q", OTHER_SCAN, yaw=1.0)
    assert response.success and (response.scan, response.node_id) == (OTHER_SCAN, "q")
    assert client.wait_for(lambda: _last_panorama(client).node_id == "q")
    assert math.isclose(_last_panorama(client).robot_yaw, 1.0, abs_tol=1e-6)  # the yaw it was given
    assert {e.target_id for e in client.adjacent_edges("").edges} == {"p"}
    bad = client.reset_robot("a", "no_such_scan")
    assert not bad.success and "unknown scan" in bad.message
    bad = client.reset_robot("zzz", SCAN)
    assert not bad.success and "unknown node 'zzz'" in bad.message
    assert client.reset_robot("a", SCAN).success


def test_latched_map_markers_pose_and_driven_path(map_server, client) -> None:
    from geometry_msgs.msg import PoseStamped
    from nav_msgs.msg import Path as PathMsg
    from visualization_msgs.msg import MarkerArray

    from crossmap_ros.nodes.common import LATCHED_QOS

    assert client.reset_robot("a", SCAN, yaw=math.pi / 2).success
    client.publish_waypoint("b")
    assert client.wait_for(lambda: _last_panorama(client).node_id == "b")
    received: dict[str, object] = {}
    # Late subscribers: transient local must hand them the last map, pose and driven path.
    for kind, msg_type, topic in (("map", MarkerArray, "/topo_map_server/map_markers"),
                                  ("pose", PoseStamped, "/topo_map_server/pose"),
                                  ("path", PathMsg, "/topo_map_server/driven_path")):
        client.node.create_subscription(msg_type, topic, lambda m, k=kind: received.__setitem__(k, m), LATCHED_QOS)
    assert wait_until(lambda: {"map", "pose", "path"} <= set(received))
    nodes_marker = [m for m in received["map"].markers if m.ns == "nodes"][0]
    assert len(nodes_marker.points) == 6
    pose = received["pose"]
    assert pose.pose.position.y == 2.0 and pose.header.frame_id == "map"
    # drove a -> b along +y: yaw pi/2, quaternion (0, 0, sin(pi/4), cos(pi/4))
    assert math.isclose(pose.pose.orientation.z, math.sin(math.pi / 4), abs_tol=1e-6)
    assert [(p.pose.position.x, p.pose.position.y) for p in received["path"].poses] == [(0.0, 0.0), (0.0, 2.0)]


def test_speed_makes_driving_take_time(nodes, tiny_world) -> None:
    from crossmap_ros.nodes.client import CrossMapClient

    # A second server in its own namespace (all its names are relative), so it cannot disturb the first.
    nodes.start("map_server", {"world": str(tiny_world), "scan": SCAN, "start_node": "a",
                               "speed_mps": 4.0}, namespace="/slow")
    with CrossMapClient("slow_client", namespace="/slow") as slow:
        assert slow.adjacent_edges("", timeout_s=20).node_id == "a"
        assert slow.wait_for(lambda: bool(slow.panoramas))
        start = time.monotonic()
        slow.publish_waypoint("b")  # 2 m at 4 m/s
        assert slow.wait_for(lambda: slow.panoramas[-1].node_id == "b", timeout_s=5)
        assert time.monotonic() - start >= 0.45
