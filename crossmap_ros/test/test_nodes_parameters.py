"""Parameters as ROS users expect: run-time changes take effect or are refused, `-p` beats the YAML.

Every parameter is either applied when set (range-checked by rclpy) or read-only, so that a set
never succeeds without effect; get_parameters reports what the node uses. The stack runs in its
own namespace so it cannot meet other modules' nodes.
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
import threading
import time
from pathlib import Path
from collections.abc import Callable
from typing import Any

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

NS = "/params"
CONFIG = Path(__file__).resolve().parents[1] / "config" / "crossmap.yaml"
Result = FollowInstruction.Result


def _wait(call: Callable[[], Any], timeout_s: float = 10.0, attempts: int = 6) -> Any:
    """The result of `call()`'s future. A request sent while a just-started node's service has
    not yet matched this client's reply reader is lost (seen once in a clean-clone run), and on a
    loaded machine a future has ended without a response (result None), so a call unanswered
    either way is sent again; parameter gets and sets may repeat."""
    for _ in range(attempts):
        future = call()
        done = threading.Event()
        future.add_done_callback(lambda _f: done.set())
        if done.wait(timeout_s) and future.result() is not None:
            return future.result()
    raise AssertionError(f"no answer from the parameter services after {attempts} calls")


def set_params(client: Any, node: str, **values: Any) -> list[Any]:
    """`ros2 param set` for each value, one call each; returns the SetParametersResults."""
    from rclpy.parameter import Parameter
    from rclpy.parameter_client import AsyncParameterClient

    remote = AsyncParameterClient(client.node, node)
    assert remote.wait_for_services(timeout_sec=60), f"{node} has no parameter services"
    results = []
    for name, value in values.items():
        results += _wait(lambda: remote.set_parameters([Parameter(name, value=value)])).results
    return results


def get_params(client: Any, node: str, *names: str) -> dict[str, Any]:
    """`ros2 param get` of several parameters, as Python values."""
    from rclpy.parameter import parameter_value_to_python
    from rclpy.parameter_client import AsyncParameterClient

    remote = AsyncParameterClient(client.node, node)
    assert remote.wait_for_services(timeout_sec=60)
    values = _wait(lambda: remote.get_parameters(list(names))).values
    return {name: parameter_value_to_python(value) for name, value in zip(names, values)}


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory: pytest.TempPathFactory) -> Path:
    cmt = write_checkpoint(tmp_path_factory.mktemp("cmt") / "walk")
    write_speaker_checkpoint(cmt)
    return cmt


@pytest.fixture(scope="module")
def client():
    from crossmap_ros.nodes.client import CrossMapClient

    with CrossMapClient("params_client", namespace=NS) as ros_client:
        yield ros_client


@pytest.fixture(scope="module")
def stack(nodes, tiny_world, checkpoint, client):
    common = {"world": str(tiny_world), "checkpoint": str(checkpoint)}
    started = {
        "map": nodes.start("map_server", {**common, "scan": SCAN, "start_node": "a"}, namespace=NS),
        "navigator": nodes.start("navigator", {**common, "max_steps": 4}, namespace=NS),
        "speaker": nodes.start("speaker", common, namespace=NS),
    }
    client.wait_until_ready(timeout_s=90)
    return started


def test_max_steps_set_at_run_time_applies_to_the_next_goal(stack, client) -> None:
    assert client.reset_robot("a", SCAN).success
    (result,) = set_params(client, f"{NS}/navigator", max_steps=2)
    assert result.successful, result.reason
    assert get_params(client, f"{NS}/navigator", "max_steps") == {"max_steps": 2}
    outcome = client.follow("walk down the corridor", timeout_s=60)
    assert outcome.reason == Result.REASON_STEP_LIMIT and len(outcome.path) == 3, outcome.message


@pytest.mark.parametrize("node, name, value, reason", [
    ("navigator", "max_steps", -5, "out of range"),
    ("navigator", "max_steps", 2.5, "Wrong parameter type"),
    ("navigator", "arrival_timeout_s", math.nan, "out of range"),
    ("navigator", "checkpoint", "/etc/shadow", "read-only"),
    ("navigator", "device", "cuda", "read-only"),
    ("speaker", "beam_size", 100000, "out of range"),
    ("speaker", "world", "/tmp", "read-only"),
    ("topo_map_server", "speed_mps", -1.0, "out of range"),
    ("topo_map_server", "world", "/tmp", "read-only"),
])
def test_invalid_or_start_up_only_values_are_refused(stack, client, node, name, value, reason) -> None:
    before = get_params(client, f"{NS}/{node}", name)
    (result,) = set_params(client, f"{NS}/{node}", **{name: value})
    assert not result.successful and reason in result.reason, result.reason
    assert get_params(client, f"{NS}/{node}", name) == before  # still reports what it uses


def test_diagnostics_period_takes_effect(stack, client) -> None:
    from diagnostic_msgs.msg import DiagnosticArray

    from crossmap_ros.nodes.common import DIAGNOSTICS_QOS

    arrivals: list[float] = []

    def on_diagnostics(msg: DiagnosticArray) -> None:
        if any(status.name == "crossmap: navigator" for status in msg.status):
            arrivals.append(time.monotonic())

    client.node.create_subscription(DiagnosticArray, "diagnostics", on_diagnostics, DIAGNOSTICS_QOS)
    # From a minute to 0.1 s: a new period must start at once, not after the old one ran out.
    assert all(r.successful for r in set_params(client, f"{NS}/navigator", diagnostics_period_s=60.0))
    time.sleep(1.5)  # past the 1 s default's next tick, after which even rcl alone waits a minute
    assert all(r.successful for r in set_params(client, f"{NS}/navigator", diagnostics_period_s=0.1))
    start = time.monotonic()
    # Counted, not timed: a loaded machine may delay callbacks, but at the old period ten
    # messages take 10 minutes, so the median gap tells the two periods apart with a wide margin.
    deadline = start + 30.0
    while sum(t > start for t in arrivals) < 11 and time.monotonic() < deadline:
        time.sleep(0.05)
    after = [t for t in arrivals if t > start]
    assert len(after) >= 11, f"{len(after)} navigator diagnostics in 30 s"
    gaps = sorted(b - a for a, b in zip(after, after[1:]))
    assert gaps[len(gaps) // 2] < 0.5, gaps
    assert all(r.successful for r in set_params(client, f"{NS}/navigator", diagnostics_period_s=1.0))


def test_speed_and_beam_size_take_effect(stack, client) -> None:
    assert all(r.successful for r in set_params(client, f"{NS}/speaker", beam_size=1))
    assert client.describe_path(["a", "b"]).success
    assert all(r.successful for r in set_params(client, f"{NS}/topo_map_server", speed_mps=4.0))
    assert client.reset_robot("a", SCAN).success
    assert client.wait_for(lambda: client.panoramas and client.panoramas[-1].node_id == "a")
    start = time.monotonic()
    client.publish_waypoint("b")  # 2 m at 4 m/s
    assert client.wait_for(lambda: client.panoramas[-1].node_id == "b", timeout_s=5)
    assert time.monotonic() - start >= 0.45
    assert all(r.successful for r in set_params(client, f"{NS}/topo_map_server", speed_mps=0.0))


def _node_command(name: str, *ros_args: str) -> list[str]:
    return [sys.executable, "-P", "-m", f"crossmap_ros.nodes.{name}", "--ros-args", *ros_args]


def test_command_line_p_overrides_the_parameter_file(nodes, client, checkpoint, tmp_path) -> None:
    """`--params-file FILE -p max_steps:=5` gives 5, whether FILE is the shipped one or sets 7."""
    shipped = yaml.safe_load(CONFIG.read_text())
    assert list(shipped) == ["/**"]  # no per-node sections, which would beat -p
    seven = tmp_path / "seven.yaml"
    seven.write_text(yaml.safe_dump({"/**": {"ros__parameters": {"max_steps": 7}}}))
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    for index, params_file in enumerate((CONFIG, seven)):
        node = f"override{index}"
        command = _node_command("navigator", "-r", f"__ns:={NS}", "-r", f"__node:={node}",
                                "--params-file", str(params_file), "-p", "max_steps:=5",
                                "-p", f"checkpoint:={checkpoint}")
        process = subprocess.Popen(command, env=env, start_new_session=True,
                                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        try:
            assert get_params(client, f"{NS}/{node}", "max_steps") == {"max_steps": 5}
        finally:
            os.killpg(process.pid, 15)
            process.wait(timeout=15)


def test_bad_start_up_value_exits_1_with_the_reason() -> None:
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    result = subprocess.run(_node_command("navigator", "-p", "max_steps:=-5"), env=env,
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 1, result.stderr
    assert "[FATAL] navigator: parameter 'max_steps'" in result.stderr and "out of range" in result.stderr
    assert "Traceback" not in result.stderr
