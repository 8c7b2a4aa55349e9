"""Many requests at once: every /describe_path call and every goal gets an answer.

Before the queues were sized, a server kept only the 10 newest requests (rclpy's default service
QoS), so most of a burst was dropped without a word. The callers here queue deeply themselves
(as CrossMapClient does), so what is measured is the servers' side.
"""

from __future__ import annotations


import pytest

pytest.importorskip("rclpy")

from test_nodes_support import (  # noqa: E402,F401  (fixtures are used by name)
    SCAN,
    client,
    nodes,
    start_burst_stack,
    tiny_world,
    wait_all,
)

from crossmap_interfaces.action import FollowInstruction  # noqa: E402
from crossmap_interfaces.srv import DescribePath  # noqa: E402

from rclpy.qos import QoSProfile  # noqa: E402

from crossmap_ros.nodes.client import CrossMapClient  # noqa: E402

Result = FollowInstruction.Result
DESCRIBE_CALLS = 50
GOALS = 20
DEEP = QoSProfile(depth=100)  # the caller's own queues: deep enough for its burst


@pytest.fixture(scope="module")
def stack(nodes, tiny_world, client, tmp_path_factory):
    start_burst_stack(nodes, tiny_world, client, tmp_path_factory.mktemp("ckpt"), beam_size=1)
    return client


def test_fifty_concurrent_describe_calls_are_each_answered(stack) -> None:
    describe = stack.node.create_client(DescribePath, "/describe_path", qos_profile=DEEP)
    assert describe.wait_for_service(timeout_sec=30)
    futures = [describe.call_async(DescribePath.Request(path=["a", "b", "c"][: 2 + i % 2]))
               for i in range(DESCRIBE_CALLS)]
    answered = wait_all(futures, 60)
    assert answered == DESCRIBE_CALLS, f"{answered} of {DESCRIBE_CALLS} describe calls answered"
    # past the speaker's 16 waiting calls the answer is "overloaded" (test_nodes_overload)
    assert all(f.result().success or f.result().message.startswith("overloaded") for f in futures)


def test_twenty_concurrent_goals_are_each_answered(stack) -> None:
    assert stack.reset_robot("a", SCAN).success
    with CrossMapClient("burst_client") as burst:
        burst.wait_until_ready(timeout_s=30, speaker=False)
        sent = [burst._follow.send_goal_async(FollowInstruction.Goal(instruction=f"walk {i}", max_steps=2))
                for i in range(GOALS)]
        answered = wait_all(sent, 30)
        assert answered == GOALS, f"{answered} of {GOALS} goals got a goal response"
        handles = [future.result() for future in sent]
        assert all(handle.accepted for handle in handles)
        results = [handle.get_result_async() for handle in handles]
        assert wait_all(results, 60) == GOALS
    reasons = [future.result().result.reason for future in results]
    assert reasons.count(Result.REASON_STEP_LIMIT) == 1, reasons  # the newest wins (pre-emption rule)
    assert reasons.count(Result.REASON_PREEMPTED) == GOALS - 1, reasons


def test_client_refuses_a_nul_byte() -> None:
    """ROS strings end at NUL: the client says so instead of sending a shortened instruction."""
    with CrossMapClient("nul_client") as nul:
        with pytest.raises(ValueError, match="NUL"):
            nul.send_goal("go to the kitchen\0 and then the roof", timeout_s=1)
        with pytest.raises(ValueError, match="NUL"):
            nul.publish_instruction("go\0", timeout_s=1)
