"""What a third party on the graph (or a broken file) can do to a run, and what it no longer can.

map_server and navigator are real processes; the test client plays the third party: it publishes
panoramas and waypoints of its own, sends instructions no one should send, and points nodes at
truncated checkpoints.
"""

from __future__ import annotations

import threading
import time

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
    write_speaker_checkpoint,
)

from crossmap_interfaces.action import FollowInstruction  # noqa: E402
from crossmap_interfaces.msg import Panorama, Waypoint  # noqa: E402

Result = FollowInstruction.Result
NEIGHBOURS = {a: {b for e in EDGES for b in e if a in e and b != a} for e in EDGES for a in e}


@pytest.fixture(scope="module")
def stack(nodes, tiny_world, client, tmp_path_factory):
    cmt = write_checkpoint(tmp_path_factory.mktemp("ckpt") / "walk")
    state = {"cmt": cmt}
    # 2 m edges at 2 m/s: a second of driving per step, time enough to interfere.
    state["map"] = nodes.start("map_server", {"world": str(tiny_world), "scan": SCAN, "start_node": "a",
                                              "speed_mps": 2.0})
    state["nav"] = nodes.start("navigator", {"checkpoint": str(cmt), "max_steps": 3, "arrival_timeout_s": 4.0})
    client.wait_until_ready(timeout_s=60, speaker=False)
    return state


@pytest.fixture()
def at_start(stack, client):
    assert client.reset_robot("a", SCAN).success
    assert client.wait_for(lambda: client.panoramas and client.panoramas[-1].node_id == "a")
    return stack


def _panorama(node_id: str, value: float = 0.5) -> Panorama:
    msg = Panorama(node_id=node_id, num_views=36, feature_dim=FEATURE_DIM)
    msg.features = np.full(36 * FEATURE_DIM, value, dtype=np.float32).tolist()
    return msg


def _running(client, instruction: str = "keep walking", max_steps: int = 3):
    """A goal and the first feedback of its run (the robot is then driving its first edge)."""
    first: list = []
    started = threading.Event()
    handle = client.send_goal(instruction, max_steps,
                              on_feedback=lambda f: (first.append(f), started.set()))
    assert handle.accepted and started.wait(10)
    return handle, first[0]


def test_panorama_of_another_node_does_not_break_the_next_run(at_start, client) -> None:
    for node_id in ("deadbeef", "b"):  # an unknown node, then a neighbour
        client.publish_panorama(_panorama(node_id))
        assert client.wait_for(lambda n=node_id: client.navigator_value("robot_node") == n)  # it arrived
    result = client.follow("walk", max_steps=1)
    assert result.reason == Result.REASON_STEP_LIMIT and result.path[0] == "a", result.message


def test_a_flood_of_made_up_nodes_evicts_nothing_the_map_server_reported(at_start, client) -> None:
    """80 panoramas of made-up nodes while idle used to evict the robot's own (64 kept): next goal ERROR."""
    assert wait_until(lambda: client.navigator_value("map_robot_node") == "a")  # the idle navigator asked
    for i in range(80):
        client.publish_panorama(_panorama(f"fake{i:03d}"))
        time.sleep(0.01)  # depth 1: give each time to arrive
    assert wait_until(lambda: client.navigator_value("robot_node") == "fake079")
    result = client.follow("walk", max_steps=1)
    assert result.reason == Result.REASON_STEP_LIMIT and result.path[0] == "a", result.message


def test_a_fake_arrival_panorama_is_not_believed(at_start, client) -> None:
    handle, first = _running(client, max_steps=1)
    client.publish_panorama(_panorama(first.next_node_id))  # "arrived", while the robot still drives
    result = client.result(handle)
    assert result.reason == Result.REASON_STEP_LIMIT, result.message
    assert client.adjacent_edges("").node_id == result.path[-1]  # the run ended on a real arrival
    assert wait_until(lambda: "ignored: the map server has the robot at a" in at_start["nav"].log_text())


def test_features_outside_the_declared_range_are_rejected(at_start, client) -> None:
    client.publish_panorama(_panorama("a", 1e38))  # finite, and absurd
    assert wait_until(lambda: "outside the declared range" in at_start["nav"].log_text())
    result = client.follow("walk", max_steps=1)
    assert result.reason == Result.REASON_STEP_LIMIT and result.path[0] == "a", result.message


def test_a_third_party_waypoint_cannot_steer_a_run(at_start, client) -> None:
    handle, first = _running(client, max_steps=2)
    spoof = Waypoint(node_id=sorted(NEIGHBOURS[first.next_node_id])[0])  # no goal id, as any teleop sends
    client._publish(client._waypoint_pub, spoof, 5)
    assert wait_until(lambda: "the active goal is" in at_start["map"].log_text()), at_start["map"].log_text()[-2000:]
    result = client.result(handle)
    assert result.reason == Result.REASON_STEP_LIMIT and len(result.path) == 3, result.message
    assert client.adjacent_edges("").node_id == result.path[-1]


def test_a_waypoint_of_another_goal_is_rejected_when_idle(at_start, client) -> None:
    client._publish(client._waypoint_pub, Waypoint(node_id="b", goal_id="deadbeef"), 5)
    assert wait_until(lambda: "'deadbeef' is not the active goal" in at_start["map"].log_text())
    assert client.adjacent_edges("").node_id == "a"


def test_invisible_instruction_is_empty_and_preempts_nothing(at_start, client) -> None:
    handle, _first = _running(client, max_steps=3)
    assert not client.send_goal("\u200b\u200c\x01\x7f\ufeff").accepted
    client.publish_instruction("\u2060\x02")
    assert wait_until(lambda: "/nav_instruction ignored: empty instruction" in at_start["nav"].log_text())
    client.cancel(handle)
    assert client.result(handle).reason == Result.REASON_CANCELED  # not PREEMPTED


@pytest.mark.parametrize("invisible", ["\ufe0f\ufe0e\u0300\u034f\u180b\u17b4", "\u3164\u115f\uffa0\u2800"])
def test_instruction_the_tokenizer_cannot_read_preempts_nothing(at_start, client, invisible: str) -> None:
    """Nonspacing marks (no tokens) and invisible letters ([UNK] alone) pass the character rule."""
    handle, _first = _running(client, max_steps=3)
    log = at_start["nav"].log_text
    before = log().count("no word the tokenizer can read")
    assert not client.send_goal(invisible).accepted
    client.publish_instruction(invisible)
    assert wait_until(lambda: log().count("no word the tokenizer can read") == before + 2), log()[-2000:]
    assert "/nav_instruction ignored: instruction has no word" in log()
    client.cancel(handle)
    assert client.result(handle).reason == Result.REASON_CANCELED  # not PREEMPTED


def test_a_goal_sent_after_a_flood_of_topic_instructions_is_not_preempted_by_them(at_start, client) -> None:
    """Newest wins by send time: topic messages still queued when a later goal arrives are older."""
    for i in range(10):
        client.publish_instruction(f"walk {i}")
    result = client.follow("keep walking", max_steps=1)
    assert result.reason == Result.REASON_STEP_LIMIT, result.message


def test_a_megabyte_instruction_is_cut_in_the_log(at_start, client) -> None:
    huge = "walk past the sofa " * 55_000  # about 1 MB
    result = client.follow(huge, max_steps=1)
    assert result.reason == Result.REASON_STEP_LIMIT and "truncated" in result.message, result.message
    log = at_start["nav"].log_text()
    assert "characters)" in log  # the cut is said
    assert max(len(line) for line in log.splitlines()) < 2000
    # The model's own truncation is logged; transformers' warning about MiniLM's 512 positions
    # (an encoder the model never runs) was misleading and is gone.
    assert "Token indices sequence length" not in log, log[-2000:]


def test_megabyte_ids_are_refused_and_cut_everywhere(at_start, client) -> None:
    """Ids and messages from the graph are bounded where taken and cut where logged or answered."""
    huge = "n" * 2_000_000
    client.publish_panorama(_panorama(huge))
    assert wait_until(lambda: "node_id of 2000000 characters" in (client.navigator_value("last_panorama_rejection")
                                                                  or ""))
    assert len(client.navigator_value("last_panorama_rejection")) < 1_000
    answer = client.adjacent_edges(huge)
    assert not answer.success and len(answer.message) < 1_000 and "2000000 characters" in answer.message
    assert len(client.reset_robot(huge, SCAN).message) < 1_000
    client._publish(client._waypoint_pub, Waypoint(node_id=huge, goal_id=huge), 5)
    assert wait_until(lambda: "rejected: goal" in at_start["map"].log_text())
    for process in (at_start["map"], at_start["nav"]):
        assert max(len(line) for line in process.log_text().splitlines()) < 2_000
    assert client.reset_robot("a", SCAN).success
    result = client.follow("walk", max_steps=1)
    assert result.reason == Result.REASON_STEP_LIMIT and result.path[0] == "a", result.message


def test_truncated_checkpoints_abort_with_the_file_named(at_start, nodes, tiny_world, tmp_path) -> None:
    from crossmap_ros.nodes.client import CrossMapClient

    cmt = write_checkpoint(tmp_path / "cut")
    write_speaker_checkpoint(cmt)
    for weights in (cmt / "model.safetensors", cmt / "speaker" / "model.safetensors"):
        weights.write_bytes(weights.read_bytes()[:100])
    navigator = nodes.start("navigator", {"checkpoint": str(cmt), "instruction_topic": "/cut/nav_instruction",
                                          "waypoint_topic": "/cut/next_waypoint", "arrival_timeout_s": 1.0},
                            namespace="/cut")
    speaker = nodes.start("speaker", {"world": str(tiny_world), "checkpoint": str(cmt),
                                      "service_name": "/cut/describe_path"}, namespace="/cut")
    with CrossMapClient("cut_client", navigator="/cut/navigator", describe_service="/cut/describe_path") as cut:
        result = cut.follow("walk", timeout_s=60)
        described = cut.describe_path(["a", "b"], timeout_s=60)
    assert result.reason == Result.REASON_ERROR and "model.safetensors" in result.message, result.message
    assert not described.success and "model.safetensors" in described.message, described.message
    assert navigator.running and speaker.running
    for process in (navigator, speaker):
        assert "Traceback" not in process.log_text(), process.log_text()[-2000:]
        process.stop()
