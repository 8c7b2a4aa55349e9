"""SIGTERM at random moments of a navigator's life: it exits 0 within 2 s and answers its goal.

Each trial starts a navigator, sends a goal whose run lasts seconds (slow simulated driving),
asks for the result at once (as any client does) and sends SIGTERM after a random delay. A few
trials here keep the suite fast; bench/bench_reliability.py runs 20.
"""

from __future__ import annotations

import os
import random
import signal
import subprocess
import time

import pytest

pytest.importorskip("rclpy")

from test_nodes_support import (  # noqa: E402,F401  (fixtures are used by name)
    SCAN,
    client,
    nodes,
    tiny_world,
    wait_until,
    write_checkpoint,
)

from crossmap_interfaces.action import FollowInstruction  # noqa: E402

Result = FollowInstruction.Result
TRIALS = 3
EXIT_LIMIT_S = 2.0


@pytest.fixture(scope="module")
def map_server(nodes, tiny_world, client):
    process = nodes.start("map_server", {"world": str(tiny_world), "scan": SCAN, "start_node": "a",
                                        "speed_mps": 4.0})  # 2 m edges take 0.5 s
    assert client.reset_robot("a", SCAN, timeout_s=60).success, process.log_text()
    return process


def test_sigterm_at_random_moments(map_server, nodes, client, tmp_path) -> None:
    checkpoint = write_checkpoint(tmp_path / "walk")
    rng = random.Random(16)
    for trial in range(TRIALS):
        navigator = nodes.start("navigator", {"checkpoint": str(checkpoint), "max_steps": 12})
        client.wait_until_ready(timeout_s=60, speaker=False)
        handle = client.send_goal("keep walking along the corridor")
        assert handle.accepted
        result = handle.get_result_async()
        time.sleep(rng.uniform(0.0, 2.0))
        start = time.monotonic()
        os.killpg(navigator.process.pid, signal.SIGTERM)
        try:
            code = navigator.process.wait(timeout=10)
        except subprocess.TimeoutExpired:
            code = None
        elapsed = time.monotonic() - start
        log = navigator.log_text()
        navigator.stop()
        assert code == 0 and elapsed < EXIT_LIMIT_S, f"trial {trial}: exit {code} after {elapsed:.1f} s\n{log[-3000:]}"
        assert "Traceback" not in log, log[-3000:]
        deadline = time.monotonic() + 3.0
        while not result.done() and time.monotonic() < deadline:
            time.sleep(0.02)
        assert result.done(), f"trial {trial}: no result reached the client\n{log[-2000:]}"
        reason = result.result().result.reason
        assert reason in (Result.REASON_ERROR, Result.REASON_STEP_LIMIT), result.result().result.message
        client.reset_robot("a", SCAN)


def _teleop_moves_the_robot(client, map_server, target: str) -> bool:
    """A waypoint without a goal id (teleoperation) to `target`, and whether the robot got there."""
    from crossmap_interfaces.msg import Waypoint

    deadline = time.monotonic() + 5.0
    while time.monotonic() < deadline:  # resent, as an operator would: discovery may still be going on
        client._publish(client._waypoint_pub, Waypoint(node_id=target), 5)
        time.sleep(0.5)
        if client.adjacent_edges("").node_id == target:
            return True
    return False


def test_a_killed_navigators_goal_does_not_outlive_it(map_server, nodes, client, tmp_path) -> None:
    """SIGKILL mid-run used to leave its goal active: every teleop waypoint was refused until the next
    navigator ran a goal. The new navigator announces no goal at start; a goal whose announcer left
    the graph is dropped even while another publisher is on the topic."""
    from std_msgs.msg import String

    from crossmap_ros.nodes.common import LATCHED_QOS

    # A third party announces a goal and leaves; a publisher that came later stays on the topic. (A
    # killed process stays in the graph until its DDS lease ends: hence the announcement at start.)
    announcer = client.node.create_publisher(String, "navigator/active_goal", LATCHED_QOS)
    client._publish(announcer, String(data="deadbeef"), 10)
    time.sleep(0.5)
    bystander = client.node.create_publisher(String, "navigator/active_goal", LATCHED_QOS)
    here = client.adjacent_edges("")
    assert not _teleop_moves_the_robot(client, map_server, here.edges[0].target_id)  # deadbeef is active
    client.node.destroy_publisher(announcer)
    time.sleep(1.0)
    assert _teleop_moves_the_robot(client, map_server, here.edges[0].target_id), map_server.log_text()[-2000:]
    assert "active goal 'deadbeef' dropped: its navigator left the graph" in map_server.log_text()
    client.node.destroy_publisher(bystander)

    checkpoint = write_checkpoint(tmp_path / "walk")
    navigator = nodes.start("navigator", {"checkpoint": str(checkpoint), "max_steps": 12})
    client.wait_until_ready(timeout_s=60, speaker=False)
    started = []
    handle = client.send_goal("keep walking along the corridor", on_feedback=started.append)
    assert handle.accepted and wait_until(lambda: started, 10)
    os.killpg(navigator.process.pid, signal.SIGKILL)
    navigator.process.wait(timeout=10)
    navigator.stop()
    time.sleep(1.0)  # the edge being driven (0.5 s) is finished
    successor = nodes.start("navigator", {"checkpoint": str(checkpoint), "max_steps": 12})
    assert wait_until(lambda: "policy from" in successor.log_text(), 60)  # (the dead one's server still shows)
    here = client.adjacent_edges("")
    assert _teleop_moves_the_robot(client, map_server, here.edges[0].target_id), map_server.log_text()[-2000:]
    successor.stop()
