"""The hostile probes of bench_reliability.py (issue 30): bursts, a default-QoS client, invisible
instructions, a spoofed-panorama flood. Each returns counts; the caller prints them with targets."""

from __future__ import annotations

import time
from typing import Any

import numpy as np

# Nonspacing marks the tokenizer strips, then invisible letters that become [UNK] alone.
INVISIBLE = ["\ufe0f", "\ufe0e", "\u0300", "\u034f", "\u180b", "\u17b4", "\u3164", "\u115f", "\uffa0", "\u2800"]


def wait_all(futures: list, timeout_s: float) -> int:
    """How many of `futures` are done once all are, or after `timeout_s`."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and not all(f.done() for f in futures):
        time.sleep(0.05)
    return sum(f.done() for f in futures)


def describe_burst(describe: Any, path: list[str], calls: int) -> dict:
    """`calls` concurrent /describe_path calls: answered, described, refused as overloaded, other failures."""
    from crossmap_interfaces.srv import DescribePath

    futures = [describe.call_async(DescribePath.Request(path=path)) for _ in range(calls)]
    answered = wait_all(futures, 120)
    answers = [f.result() for f in futures if f.done()]
    overloaded = sum(not a.success and a.message.startswith("overloaded") for a in answers)
    ok = sum(a.success for a in answers)
    return {"calls": calls, "answered": answered, "ok": ok, "overloaded": overloaded,
            "other": len(answers) - ok - overloaded}


def goal_burst(follow: Any, goals: int, max_steps: int = 2) -> dict:
    """`goals` concurrent goals: goal responses, accepted, rejected, results of the accepted ones."""
    from crossmap_interfaces.action import FollowInstruction

    sent = [follow.send_goal_async(FollowInstruction.Goal(instruction=f"walk ahead {i}", max_steps=max_steps))
            for i in range(goals)]
    responded = wait_all(sent, 60)
    handles = [f.result() for f in sent if f.done()]
    accepted = [h for h in handles if h.accepted]
    results = [h.get_result_async() for h in accepted]
    resulted = wait_all(results, 120)
    reasons = [f.result().result.reason for f in results if f.done()]
    return {"goals": goals, "responded": responded, "accepted": len(accepted),
            "rejected": len(handles) - len(accepted), "results": resulted,
            "preempted": reasons.count(FollowInstruction.Result.REASON_PREEMPTED)}


def default_qos_bursts(client: Any, goals: int, calls: int, path: list[str]) -> dict:
    """The same bursts from clients with rclpy's default QoS (depth 10), as third-party tools use."""
    from crossmap_interfaces.action import FollowInstruction
    from crossmap_interfaces.srv import DescribePath
    from rclpy.action import ActionClient

    from crossmap_ros.nodes import names

    action = ActionClient(client.node, FollowInstruction, names.of_node(names.NAVIGATOR, names.FOLLOW_INSTRUCTION))
    describe = client.node.create_client(DescribePath, names.DESCRIBE_PATH)
    try:
        if not (action.wait_for_server(timeout_sec=30) and describe.wait_for_service(timeout_sec=30)):
            raise TimeoutError("default-QoS clients did not see the navigator or the speaker in 30 s")
        return {"goals": goal_burst(action, goals), "describe": describe_burst(describe, path, calls)}
    finally:
        action.destroy()
        client.node.destroy_client(describe)


def invisible_instructions(client: Any, max_steps: int) -> dict:
    """Each invisible instruction as a goal and on the topic while a goal runs: refused, nothing pre-empted."""
    from crossmap_interfaces.action import FollowInstruction

    running = client.send_goal("keep walking through the house", max_steps=max_steps)
    result = running.get_result_async() if running.accepted else None
    rejected = 0
    for char in INVISIBLE:
        handle = client.send_goal(char * 3, max_steps=2)
        rejected += not handle.accepted
        if handle.accepted:  # should not happen: let it end before the next probe
            client.result(handle, timeout_s=60)
        client.publish_instruction(char * 3)
    ended = result is not None and wait_all([result], 120) == 1
    reason = result.result().result.reason if ended else None
    return {"instructions": len(INVISIBLE), "rejected": rejected,
            "running_preempted": reason == FollowInstruction.Result.REASON_PREEMPTED, "running_ended": ended}


def spoofed_panorama_flood(client: Any, count: int, feature_dim: int, max_steps: int) -> dict:
    """`count` valid panoramas of made-up nodes while idle, then a goal: it must not end in ERROR."""
    from crossmap_interfaces.action import FollowInstruction
    from crossmap_interfaces.msg import Panorama

    features = np.full(36 * feature_dim, 0.5, dtype=np.float32).tolist()
    for i in range(count):
        client.publish_panorama(Panorama(node_id=f"made_up_{i:04d}", num_views=36, feature_dim=feature_dim,
                                         features=features))
    result = client.follow("walk ahead and stop", max_steps=max_steps, timeout_s=60)
    if result is None:
        return {"panoramas": count, "reason": "goal rejected", "ok": False}
    return {"panoramas": count, "reason": result.message,
            "ok": result.reason != FollowInstruction.Result.REASON_ERROR}
