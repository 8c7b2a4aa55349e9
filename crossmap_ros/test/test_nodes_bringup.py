"""bringup (all three nodes in one process) with the shipped parameter file and command-line overrides."""

from __future__ import annotations

from pathlib import Path

import pytest

pytest.importorskip("rclpy")

from test_nodes_support import (  # noqa: E402,F401  (fixtures are used by name)
    SCAN,
    client,
    nodes,
    tiny_world,
    wait_until,
    write_checkpoint,
    write_speaker_checkpoint,
)

from crossmap_interfaces.action import FollowInstruction  # noqa: E402

CONFIG = Path(__file__).resolve().parents[1] / "config" / "crossmap.yaml"


def test_bringup_navigates_and_describes(nodes, tiny_world, client, tmp_path) -> None:
    cmt = write_checkpoint(tmp_path / "walk")
    write_speaker_checkpoint(cmt)
    process = nodes.start("bringup", {"world": str(tiny_world), "checkpoint": str(cmt), "max_steps": 2},
                          params_file=CONFIG)
    client.wait_until_ready(timeout_s=60)
    assert client.reset_robot("a", SCAN).success
    result = client.follow("walk to the end of the corridor")
    assert result.reason == FollowInstruction.Result.REASON_STEP_LIMIT and len(result.path) == 3, result.message
    assert client.wait_for(lambda: client.paths and list(client.paths[-1].path) == list(result.path))
    assert client.describe_path([]).success
    assert process.running
    assert process.stop() == 0, process.log_text()  # SIGTERM is a clean shutdown


def test_sigterm_while_nodes_start_is_a_clean_shutdown(nodes, tiny_world, tmp_path) -> None:
    """SIGTERM right after the map server is up, while the navigator still loads its model.

    rclpy reports that shutdown as RCLError ("context is invalid") from the node being built;
    it must still end the process with 0 and no traceback.
    """
    cmt = write_checkpoint(tmp_path / "walk")
    write_speaker_checkpoint(cmt)
    process = nodes.start("bringup", {"world": str(tiny_world), "checkpoint": str(cmt)}, params_file=CONFIG)
    assert wait_until(lambda: "[topo_map_server]: world" in process.log_text() or not process.running, 60)
    assert process.stop() == 0, process.log_text()
    assert "Traceback" not in process.log_text()
