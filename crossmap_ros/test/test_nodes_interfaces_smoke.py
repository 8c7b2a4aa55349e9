"""Two-process smoke test of the custom interfaces: each service and the action round-trips.

The servers run in a child process (this file with `--serve`), the clients in the test process, so
the generated type support is exercised across a real DDS hop, not just imported.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator

import pytest

rclpy = pytest.importorskip("rclpy")

from crossmap_interfaces.action import FollowInstruction  # noqa: E402
from crossmap_interfaces.msg import Edge  # noqa: E402
from crossmap_interfaces.srv import DescribePath, GetAdjacentEdges  # noqa: E402
from rclpy.action import ActionClient, ActionServer, CancelResponse  # noqa: E402
from rclpy.callback_groups import ReentrantCallbackGroup  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.node import Node  # noqa: E402

TIMEOUT_S = 20.0


class _SmokeServers(Node):
    """Minimal servers with fixed, recognisable answers."""

    def __init__(self) -> None:
        super().__init__("interfaces_smoke_server")
        self.create_service(GetAdjacentEdges, "smoke/get_adjacent_edges", self._edges)
        self.create_service(DescribePath, "smoke/describe_path", self._describe)
        ActionServer(
            self, FollowInstruction, "smoke/follow_instruction", self._follow,
            cancel_callback=lambda _goal: CancelResponse.ACCEPT,
            callback_group=ReentrantCallbackGroup(),  # so a cancel is served while a goal runs
        )

    def _edges(self, request: GetAdjacentEdges.Request, response: GetAdjacentEdges.Response):
        response.success = True
        response.node_id = request.node_id or "a"
        edge = Edge(source_id=response.node_id, target_id="b", yaw=1.5, elevation=0.1, distance=2.0)
        edge.target_position.x = 2.0
        response.edges = [edge]
        return response

    def _describe(self, request: DescribePath.Request, response: DescribePath.Response):
        response.success = True
        response.path = list(request.path)
        response.instruction = "walk " + " then ".join(request.path)
        return response

    def _follow(self, goal_handle) -> FollowInstruction.Result:
        result = FollowInstruction.Result()
        path = ["a"]
        for step in range(1, goal_handle.request.max_steps + 1):
            if not self.context.ok():  # SIGTERM: stop so the process can exit
                goal_handle.abort()
                return result
            if goal_handle.is_cancel_requested:
                goal_handle.canceled()
                result.reason = FollowInstruction.Result.REASON_CANCELED
                result.path = path
                return result
            path.append(f"n{step}")
            goal_handle.publish_feedback(FollowInstruction.Feedback(
                step=step, current_node_id=path[-2], next_node_id=path[-1], probability=0.5))
            time.sleep(0.05)
        goal_handle.succeed()
        result.success = True
        result.reason = FollowInstruction.Result.REASON_STOPPED
        result.message = goal_handle.request.instruction
        result.path = path
        result.path_length = float(len(path) - 1)
        return result


def _serve() -> None:
    from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor

    rclpy.init()
    node = _SmokeServers()
    executor = MultiThreadedExecutor()
    executor.add_node(node)
    try:
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


@pytest.fixture(scope="module")
def server() -> Iterator[subprocess.Popen]:
    proc = subprocess.Popen([sys.executable, __file__, "--serve"], start_new_session=True)
    yield proc
    os.killpg(proc.pid, signal.SIGTERM)
    try:
        proc.wait(timeout=10)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()


class _Client:
    """A client node on its own context and executor (the global executor is bound to the default one)."""

    def __init__(self) -> None:
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node("interfaces_smoke_client", context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def wait(self, future, timeout: float = TIMEOUT_S):
        self.executor.spin_until_future_complete(future, timeout_sec=timeout)
        assert future.done(), "no answer in time"
        return future.result()

    def call(self, srv_type, name: str, request):
        """Wait for the service, then call; resend if discovery had not fully settled."""
        client = self.node.create_client(srv_type, name)
        assert client.wait_for_service(timeout_sec=TIMEOUT_S), f"{name} never appeared"
        for _attempt in range(3):
            future = client.call_async(request)
            self.executor.spin_until_future_complete(future, timeout_sec=TIMEOUT_S / 3)
            if future.done():
                return future.result()
            client.remove_pending_request(future)
        raise AssertionError(f"{name} did not answer")

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)


@pytest.fixture()
def client(server: subprocess.Popen) -> Iterator[_Client]:
    client = _Client()
    yield client
    client.close()


def test_get_adjacent_edges_round_trip(client: _Client) -> None:
    response = client.call(GetAdjacentEdges, "smoke/get_adjacent_edges",
                     GetAdjacentEdges.Request(node_id="start"))
    assert response.success and response.node_id == "start"
    (edge,) = response.edges
    assert (edge.source_id, edge.target_id, edge.yaw, edge.distance) == ("start", "b", 1.5, 2.0)
    assert edge.target_position.x == 2.0


def test_describe_path_round_trip(client: _Client) -> None:
    response = client.call(DescribePath, "smoke/describe_path", DescribePath.Request(path=["x", "y"]))
    assert response.success and list(response.path) == ["x", "y"]
    assert response.instruction == "walk x then y"


def _send_goal(client: _Client, goal: FollowInstruction.Goal, feedback: list):
    action = ActionClient(client.node, FollowInstruction, "smoke/follow_instruction")
    assert action.wait_for_server(timeout_sec=TIMEOUT_S), "action server never appeared"
    handle = client.wait(action.send_goal_async(goal, feedback_callback=lambda m: feedback.append(m.feedback)))
    assert handle.accepted
    return handle


def test_follow_instruction_feedback_and_result(client: _Client) -> None:
    feedback: list = []
    handle = _send_goal(client, FollowInstruction.Goal(instruction="go", max_steps=3), feedback)
    result = client.wait(handle.get_result_async()).result
    assert result.success and result.reason == FollowInstruction.Result.REASON_STOPPED
    assert list(result.path) == ["a", "n1", "n2", "n3"] and result.message == "go"
    assert [f.step for f in feedback] == [1, 2, 3]


def test_follow_instruction_cancel(client: _Client) -> None:
    handle = _send_goal(client, FollowInstruction.Goal(instruction="go", max_steps=200), [])
    cancel = client.wait(handle.cancel_goal_async())
    assert len(cancel.goals_canceling) == 1
    result = client.wait(handle.get_result_async()).result
    assert result.reason == FollowInstruction.Result.REASON_CANCELED and not result.success


if __name__ == "__main__" and "--serve" in sys.argv:
    _serve()
