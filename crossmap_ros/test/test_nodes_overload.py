"""Bursts past what the servers hold: every call and every goal is answered, none dropped silently.

The callers use the stack's own QoS (`SERVICE_QOS`, `ACTION_QOS`, as CrossMapClient does), so what
is measured is the servers' side: a describe call past the speaker's queue is answered
"overloaded ...", a goal past the navigator's bound of live goals is REJECTED; before, 99 of 200
describe calls and about a third of 150 goals got no answer at all.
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
from rclpy.action import ActionClient  # noqa: E402

from crossmap_ros.nodes.client import CrossMapClient  # noqa: E402

Result = FollowInstruction.Result
DESCRIBE_CALLS = 200
GOALS = 150
DEFAULT_QOS_GOALS = 10  # rclpy's default depth: what a third-party client can send at once


@pytest.fixture(scope="module")
def stack(nodes, tiny_world, client, tmp_path_factory):
    return client, start_burst_stack(nodes, tiny_world, client, tmp_path_factory.mktemp("ckpt"), beam_size=3)


def test_two_hundred_concurrent_describe_calls_are_each_answered_done_or_overloaded(stack) -> None:
    client, _ = stack
    requests = [DescribePath.Request(path=["a", "b", "c", "d"][: 2 + i % 3]) for i in range(DESCRIBE_CALLS)]
    futures = [client._describe.call_async(request) for request in requests]
    answered = wait_all(futures, 90)
    assert answered == DESCRIBE_CALLS, f"{answered} of {DESCRIBE_CALLS} describe calls answered"
    answers = [f.result() for f in futures]
    unexplained = [a.message for a in answers if not a.success and not a.message.startswith("overloaded")]
    assert not unexplained, unexplained[:3]
    assert any(a.success for a in answers)
    # a call is described in tens of ms and 200 arrive within a second: the bound is reached, and
    # the calls past it are answered at once instead of waiting out the burst
    assert any("at most 16" in a.message for a in answers), "no call was answered overloaded"
    assert client.describe_path(["a", "b"]).success  # and it serves normally afterwards


def test_a_burst_of_150_goals_is_each_rejected_or_accepted_and_ended(stack) -> None:
    client, navigator = stack
    assert client.reset_robot("a", SCAN).success
    with CrossMapClient("burst_client") as burst:
        burst.wait_until_ready(timeout_s=30, speaker=False)
        sent = [burst._follow.send_goal_async(FollowInstruction.Goal(instruction=f"walk {i}", max_steps=2))
                for i in range(GOALS)]
        answered = wait_all(sent, 60)
        assert answered == GOALS, f"{answered} of {GOALS} goals got a goal response"
        accepted = [f.result() for f in sent if f.result().accepted]
        results = [handle.get_result_async() for handle in accepted]
        assert wait_all(results, 90) == len(accepted), f"of {len(accepted)} accepted goals, some got no result"
    reasons = [future.result().result.reason for future in results]
    assert reasons.count(Result.REASON_STEP_LIMIT) + reasons.count(Result.REASON_STOPPED) <= 1, reasons
    rejected = GOALS - len(accepted)
    if rejected:  # each rejection names its reason in the log
        assert navigator.log_text().count("goal rejected: overloaded") == rejected
    follow = client.follow("walk ahead", max_steps=2, timeout_s=30)  # and it serves normally afterwards
    assert follow.reason in (Result.REASON_STEP_LIMIT, Result.REASON_STOPPED), follow


def test_a_default_qos_client_gets_every_goal_of_its_depth_answered(stack) -> None:
    """rclpy's default action QoS (depth 10) on the client: a burst of its depth all answered."""
    client, _ = stack
    default = ActionClient(client.node, FollowInstruction, "navigator/follow_instruction")
    try:
        assert default.wait_for_server(timeout_sec=30)
        sent = [default.send_goal_async(FollowInstruction.Goal(instruction=f"walk {i}", max_steps=2))
                for i in range(DEFAULT_QOS_GOALS)]
        assert wait_all(sent, 60) == DEFAULT_QOS_GOALS
        accepted = [f.result() for f in sent if f.result().accepted]
        results = [handle.get_result_async() for handle in accepted]
        assert wait_all(results, 60) == len(accepted)
    finally:
        default.destroy()
