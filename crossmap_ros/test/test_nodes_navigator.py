"""navigator with map_server, both real processes: action, topic, cancel, pre-emption, bad inputs.

The policy is a tiny untrained CMT whose STOP score is biased so that it always moves
(test_nodes_support.write_checkpoint), which makes the step limit the normal end of a run.
"""

from __future__ import annotations

import json
import math
import threading
import uuid

import numpy as np
import pytest

pytest.importorskip("rclpy")

from test_nodes_support import (  # noqa: E402,F401  (fixtures are used by name)
    EDGES,
    FEATURE_DIM,
    SCAN,
    client,
    nodes,
    tiny_world,
    wait_until,
    write_checkpoint,
)

from crossmap_interfaces.action import FollowInstruction  # noqa: E402
from crossmap_interfaces.msg import Panorama  # noqa: E402

Result = FollowInstruction.Result
ADJACENT = {frozenset(edge) for edge in EDGES}
LONG = " ".join(["walk past the sofa and the lamp"] * 8)  # > 40 subwords, the test checkpoint's width


@pytest.fixture(scope="module")
def checkpoints(tmp_path_factory):
    root = tmp_path_factory.mktemp("checkpoints")
    return {name: write_checkpoint(root / name, name if name in ("walk", "stop") else "walk",
                                   view_dim=32 if name == "wide" else FEATURE_DIM)
            for name in ("walk", "stop", "wide")}


MAP_PARAMS = {"scan": SCAN, "start_node": "a", "speed_mps": 8.0}  # 2 m edges take 0.25 s


@pytest.fixture(scope="module")
def stack(nodes, tiny_world, checkpoints, client):
    """map_server + navigator; the map server handle is replaceable (see the restart test)."""
    state = {"map": nodes.start("map_server", {"world": str(tiny_world), **MAP_PARAMS})}
    state["nav"] = nodes.start("navigator", {"checkpoint": str(checkpoints["walk"]), "max_steps": 4,
                                             "service_timeout_s": 1.5, "arrival_timeout_s": 3.0})
    client.wait_until_ready(timeout_s=60, speaker=False)
    return state


@pytest.fixture()
def at_start(stack, client):
    """Every test starts with the robot at node a of the corridor scan."""
    assert client.reset_robot("a", SCAN).success
    assert client.wait_for(lambda: client.panoramas and client.panoramas[-1].node_id == "a")
    return stack


def _check_path(path) -> None:
    assert path[0] == "a"
    for a, b in zip(path, path[1:]):
        assert frozenset((a, b)) in ADJACENT, f"{a} -> {b} is not an edge"


def test_action_feedback_result_and_arrival(at_start, client) -> None:
    feedback: list = []
    result = client.follow("walk down the corridor", max_steps=3, on_feedback=feedback.append)
    assert result.reason == Result.REASON_STEP_LIMIT and not result.success, result.message
    assert len(result.path) == 4
    _check_path(result.path)
    assert math.isclose(result.path_length, 6.0)
    assert [f.step for f in feedback] == [1, 2, 3]
    assert [f.next_node_id for f in feedback] == list(result.path[1:])
    assert all(0.0 < f.probability <= 1.0 and f.stop_probability < 0.5 for f in feedback)
    assert [w.node_id for w in client.waypoints[-3:]] == list(result.path[1:])
    assert client.adjacent_edges("").node_id == result.path[-1]  # the robot arrived


def test_stop_ends_with_success(nodes, tiny_world, checkpoints, at_start) -> None:
    from crossmap_ros.nodes.client import CrossMapClient

    # Its own namespace, but the shared map server's panoramas and edges (absolute names).
    topics = {"panorama_topic": "/panorama", "edges_service": "/topo_map_server/get_adjacent_edges"}
    nodes.start("navigator", {"checkpoint": str(checkpoints["stop"]), **topics}, namespace="/stopper")
    with CrossMapClient("stop_client", navigator="/stopper/navigator") as stopper:
        result = stopper.follow("stay here", timeout_s=60)
    assert result.success and result.reason == Result.REASON_STOPPED and list(result.path) == ["a"]


def test_words_it_cannot_place_are_named_in_feedback_and_result(nodes, tiny_world, checkpoints, at_start,
                                                                 tmp_path) -> None:
    """Issue 27: misheard words are read as the lexicon's (downn -> down, coridor -> corridor); what
    it cannot place is named so a user can rephrase."""
    import shutil

    from crossmap_ros.model.lexicon import write_lexicon
    from crossmap_ros.nodes.client import CrossMapClient

    lexical = tmp_path / "lexical"
    shutil.copytree(checkpoints["stop"], lexical)  # stops at once: the shared map server takes no waypoint of it
    write_lexicon(lexical, ["walk down the corridor to the kitchen"], "test")
    topics = {"panorama_topic": "/panorama", "edges_service": "/topo_map_server/get_adjacent_edges"}
    nodes.start("navigator", {"checkpoint": str(lexical), **topics}, namespace="/lexical")
    feedback: list = []
    with CrossMapClient("lexical_client", navigator="/lexical/navigator") as lexical_client:
        result = lexical_client.follow("Walk downn the coridor to the kitchen by the zorblat",
                                       on_feedback=feedback.append, timeout_s=60)
    assert result.success and list(result.unknown_words) == ["by", "zorblat"]
    assert "did not understand 'by', 'zorblat'" in result.message
    assert feedback and all(list(f.unknown_words) == ["by", "zorblat"] for f in feedback)


def test_topic_instruction_drives_and_publishes_the_path(at_start, client) -> None:
    before = len(client.paths)
    client.publish_instruction("  go to the room on the right  ")
    assert client.wait_for(lambda: len(client.paths) > before, timeout_s=20)
    last = client.paths[-1]
    assert str(uuid.UUID(last.goal_id)) == last.goal_id and last.instruction == "go to the room on the right"
    assert len(last.path) == 5 and last.reason == Result.REASON_STEP_LIMIT  # max_steps parameter: 4
    _check_path(last.path)
    assert client.adjacent_edges("").node_id == last.path[-1]


def _first_feedback(client, instruction: str, max_steps: int = 12):
    started = threading.Event()
    handle = client.send_goal(instruction, max_steps, on_feedback=lambda _f: started.set())
    assert handle.accepted and started.wait(10)
    return handle


def test_cancel_stops_at_the_next_node(at_start, client) -> None:
    handle = _first_feedback(client, "keep walking")
    assert len(client.cancel(handle).goals_canceling) == 1
    result = client.result(handle)
    assert result.reason == Result.REASON_CANCELED and not result.success
    assert 2 <= len(result.path) < 12
    _check_path(result.path)
    assert client.adjacent_edges("").node_id == result.path[-1]


def test_new_instruction_preempts_the_running_one(at_start, client) -> None:
    first = _first_feedback(client, "keep walking")
    second = client.send_goal("now go somewhere else", max_steps=1)
    old, new = client.result(first), client.result(second)
    assert old.reason == Result.REASON_PREEMPTED and "newer instruction" in old.message
    assert new.reason == Result.REASON_STEP_LIMIT and new.path[0] == old.path[-1]


def test_empty_instructions_are_rejected_and_preempt_nothing(at_start, client) -> None:
    nav = at_start["nav"]
    assert not client.send_goal("   ").accepted
    client.publish_instruction("\t ")
    assert wait_until(lambda: "goal rejected: empty instruction" in nav.log_text()
                      and "/nav_instruction ignored: empty instruction" in nav.log_text())
    assert client.follow("walk", max_steps=1).reason == Result.REASON_STEP_LIMIT  # still serving


def test_long_instruction_is_truncated_with_a_warning(at_start, client) -> None:
    result = client.follow(LONG, max_steps=1)
    assert result.reason == Result.REASON_STEP_LIMIT and "truncated" in result.message
    assert wait_until(lambda: "longer than 40 subwords: truncated" in at_start["nav"].log_text())


def _panorama(node_id: str, values: np.ndarray, feature_dim: int = FEATURE_DIM) -> Panorama:
    msg = Panorama(node_id=node_id, num_views=36, feature_dim=feature_dim)
    msg.features = values.astype(np.float32).ravel().tolist()
    return msg


def test_bad_panoramas_are_dropped_with_a_reason(at_start, client) -> None:
    nav = at_start["nav"]
    nan = np.zeros((36, FEATURE_DIM))
    nan[3, 2] = np.nan
    # One at a time: the panorama topic keeps only the latest sample (depth 1), by design.
    for values, reason in ((np.zeros(10), "do not fill num_views x feature_dim"),
                           (nan, "features contain NaN or inf")):
        client.publish_panorama(_panorama("a", values))
        assert wait_until(lambda r=reason: r in nav.log_text()), nav.log_text()[-2000:]
    assert client.reset_robot("a", SCAN).success  # a valid panorama of the robot's node again
    result = client.follow("walk", max_steps=1)
    assert result.reason == Result.REASON_STEP_LIMIT and result.path[0] == "a"


def test_checkpoint_missing_or_mismatching(nodes, tiny_world, checkpoints, tmp_path, at_start) -> None:
    from crossmap_ros.nodes.client import CrossMapClient

    broken = write_checkpoint(tmp_path / "broken")
    meta = json.loads((broken / "config.json").read_text())
    meta["config"]["ff_dim"] = 48  # config no longer matches the weights
    (broken / "config.json").write_text(json.dumps(meta))
    cases = {
        "missing": (str(tmp_path / "nowhere"), "checkpoint directory not found"),
        "broken": (str(broken), "config does not match weights"),
        "wide": (str(checkpoints["wide"]), "feature_dim 16 does not match the policy's view_dim 32"),
    }
    for name, (path, expected) in cases.items():
        topics = {"panorama_topic": "/panorama", "edges_service": "/topo_map_server/get_adjacent_edges",
                  "arrival_timeout_s": 1.0}
        process = nodes.start("navigator", {"checkpoint": path, **topics}, namespace=f"/{name}")
        with CrossMapClient(f"{name}_client", navigator=f"/{name}/navigator") as other:
            result = other.follow("walk", timeout_s=60)
        assert result.reason == Result.REASON_ERROR and expected in result.message, result.message
        assert expected in process.log_text() and process.running
        process.stop()


def _navigator_status(client):
    """The navigator's latest diagnostics status (None before the first)."""
    with client._lock:
        return next((s for s in reversed(client.diagnostics) if s.hardware_id == client._navigator_name), None)


def _status_is(client, level: int, text: str) -> bool:
    status = _navigator_status(client)
    return status is not None and status.level == level and text in status.message


def test_map_server_down_then_back(nodes, tiny_world, at_start, client) -> None:
    from diagnostic_msgs.msg import DiagnosticStatus

    at_start["map"].stop()
    assert client.wait_for(lambda: client.navigator_value("map_server") == "not available", timeout_s=30)
    # Diagnostics say so (they said OK "idle" while no goal could run).
    assert client.wait_for(lambda: _status_is(client, DiagnosticStatus.ERROR, "map server not available: no server on"),
                           timeout_s=10), _navigator_status(client)
    result = client.follow("walk", max_steps=2)
    assert result.reason == Result.REASON_ERROR and "map server not available" in result.message
    assert at_start["nav"].running
    at_start["map"] = nodes.start("map_server", {"world": str(tiny_world), **MAP_PARAMS})
    client.wait_until_ready(timeout_s=30, speaker=False)
    # The navigator discovers the new server on its own schedule; its diagnostics say when.
    assert client.wait_for(lambda: client.navigator_value("map_server") == "available", timeout_s=30)
    # Until the new server has matched the navigator's reply reader, a call can still time out
    # (seen once in a clean-clone run); that goal ends with the reason, and a later one succeeds.
    for _ in range(3):
        result = client.follow("walk", max_steps=2)
        if result.reason != Result.REASON_ERROR:
            break
        assert "did not answer" in result.message, result.message
    assert result.reason == Result.REASON_STEP_LIMIT and result.path[0] == "a", result.message
    assert client.wait_for(lambda: _status_is(client, DiagnosticStatus.OK, "idle"), timeout_s=10), \
        _navigator_status(client)


def test_diagnostics_warn_while_the_map_server_does_not_answer(nodes, checkpoints) -> None:
    """A map server that is in the graph but never takes a call (its node is not spun): WARN, with
    the reason, while the service itself shows as available."""
    import rclpy
    from diagnostic_msgs.msg import DiagnosticStatus

    from crossmap_interfaces.srv import GetAdjacentEdges
    from crossmap_ros.nodes.client import CrossMapClient
    from crossmap_ros.nodes.common import SERVICE_QOS

    context = rclpy.Context()
    rclpy.init(context=context)
    mute = rclpy.create_node("topo_map_server", namespace="/mute", context=context)
    mute.create_service(GetAdjacentEdges, "~/get_adjacent_edges", lambda _request, response: response,
                        qos_profile=SERVICE_QOS)
    navigator = nodes.start("navigator", {"checkpoint": str(checkpoints["walk"])}, namespace="/mute")
    try:
        with CrossMapClient("mute_client", namespace="/mute") as watcher:
            expected = "map server did not answer topo_map_server/get_adjacent_edges within 1.0 s"
            assert watcher.wait_for(lambda: _status_is(watcher, DiagnosticStatus.WARN, expected), timeout_s=60), \
                (_navigator_status(watcher), navigator.log_text()[-2000:])
            assert watcher.navigator_value("map_server") == "available"
    finally:
        navigator.stop()
        mute.destroy_node()
        rclpy.try_shutdown(context=context)


def test_a_second_navigator_of_the_same_name_is_reported(nodes, stack, checkpoints, client) -> None:
    """Two navigators by one name (ros2 run navigator beside bringup): both say so, loudly."""
    from diagnostic_msgs.msg import DiagnosticStatus

    expected = "2 action servers on /navigator/follow_instruction: another navigator runs under this name"
    second = nodes.start("navigator", {"checkpoint": str(checkpoints["walk"])})
    try:
        assert wait_until(lambda: expected in second.log_text(), 60), second.log_text()[-2000:]
        assert wait_until(lambda: expected in stack["nav"].log_text(), 10), stack["nav"].log_text()[-2000:]
        assert client.wait_for(lambda: _status_is(client, DiagnosticStatus.ERROR, expected), timeout_s=10)
    finally:
        second.stop()
    # A navigator stopped cleanly leaves the graph at once (it lingered ~20 s, till its DDS lease ended).
    assert wait_until(lambda: "/navigator/follow_instruction has one action server again" in stack["nav"].log_text(),
                      8), stack["nav"].log_text()[-2000:]
    assert client.wait_for(lambda: _status_is(client, DiagnosticStatus.OK, "idle"), timeout_s=10), \
        _navigator_status(client)


def test_a_reset_during_a_run_ends_it_at_once(nodes, tiny_world, checkpoints) -> None:
    """A reset mid-drive (back to the node the run started at, or elsewhere) ends the run with the
    reason at once; it used to wait out the arrival timeout (10 s by default) for a panorama of
    the waypoint that would never come."""
    import time

    from crossmap_ros.nodes.client import CrossMapClient

    nodes.start("map_server", {"world": str(tiny_world), "scan": SCAN, "start_node": "a", "speed_mps": 1.0},
                namespace="/reset")  # 2 m edges take 2 s
    nodes.start("navigator", {"checkpoint": str(checkpoints["walk"]), "max_steps": 6}, namespace="/reset")
    with CrossMapClient("reset_client", namespace="/reset") as other:
        other.wait_until_ready(timeout_s=60, speaker=False)
        for to in ("a", "f"):
            assert other.reset_robot("a", SCAN).success
            feedback: list = []
            handle = other.send_goal("walk down the corridor", on_feedback=feedback.append)
            assert handle.accepted and wait_until(lambda: feedback, 30)
            time.sleep(0.5)  # on its first edge
            assert other.reset_robot(to, SCAN).success
            reset_s = time.monotonic()
            result = other.result(handle, timeout_s=30)
            elapsed = time.monotonic() - reset_s
            assert result.reason == Result.REASON_ERROR, result.message
            assert f"the robot was reset to '{to}' during the run" in result.message, result.message
            assert elapsed < 3.0, f"{elapsed:.1f} s after the reset (the arrival timeout is 10 s)"
            assert list(result.path) == ["a"]  # the edge it was driving was not driven
