"""REP 103 headings at the ROS boundary, devices that do not exist, launches that cannot work.

The heading conversion is the one place where the core's R2R convention (clockwise from +y) meets
REP 103 yaw (counter-clockwise from +x); the node tests check that every interface speaks yaw.
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("rclpy")

from test_nodes_support import tiny_world, write_checkpoint  # noqa: E402,F401  (fixtures are used by name)

from crossmap_ros.nodes.common import device_problem, r2r_heading, ros_yaw  # noqa: E402
from crossmap_ros.nodes.launching import launch_problems  # noqa: E402
from crossmap_ros.world.graph import NavGraph  # noqa: E402

# (R2R heading, REP 103 yaw): facing +y, +x, -y, -x.
PAIRS = [(0.0, math.pi / 2), (math.pi / 2, 0.0), (math.pi, -math.pi / 2), (3 * math.pi / 2, math.pi)]


@pytest.mark.parametrize("heading, yaw", PAIRS)
def test_known_directions(heading: float, yaw: float) -> None:
    assert math.isclose(ros_yaw(heading), yaw, abs_tol=1e-12)
    assert math.isclose(r2r_heading(yaw), heading, abs_tol=1e-12)


def test_round_trip_and_ranges() -> None:
    for k in range(-40, 41):
        heading = k * 0.37
        yaw = ros_yaw(heading)
        assert -math.pi < yaw <= math.pi
        back = r2r_heading(yaw)
        assert 0.0 <= back < 2 * math.pi
        assert math.isclose(math.cos(back), math.cos(heading), abs_tol=1e-9)
        assert math.isclose(math.sin(back), math.sin(heading), abs_tol=1e-9)
        # and the yaw itself is right: R2R's heading points along (sin h, cos h) in (x, y)
        expected = math.atan2(math.cos(heading), math.sin(heading))
        assert math.isclose(math.cos(yaw), math.cos(expected), abs_tol=1e-9)
        assert math.isclose(math.sin(yaw), math.sin(expected), abs_tol=1e-9)


def test_the_core_heading_of_an_edge_becomes_its_yaw() -> None:
    """An edge towards +x has R2R heading pi/2 in the world code and yaw 0 on the interfaces."""
    import networkx as nx
    import numpy as np

    nx_graph = nx.Graph()
    for vp, xyz in {"o": (0.0, 0.0, 1.5), "x": (1.0, 0.0, 1.5), "y": (0.0, 1.0, 1.5)}.items():
        nx_graph.add_node(vp, position=np.array(xyz), height=1.5)
    nx_graph.add_edges_from([("o", "x"), ("o", "y")])
    graph = NavGraph("s", nx_graph)
    (to_x, _, _), (to_y, _, _) = graph.relative("o", "x"), graph.relative("o", "y")
    assert math.isclose(ros_yaw(to_x), 0.0, abs_tol=1e-9)
    assert math.isclose(ros_yaw(to_y), math.pi / 2, abs_tol=1e-9)


def test_device_problems() -> None:
    import torch

    assert device_problem("cpu") == ""
    assert "not a torch device" in device_problem("gpu")
    assert "only cpu and cuda" in device_problem("meta")
    if not torch.cuda.is_available():
        assert "not available" in device_problem("cuda")
    assert "not available" in device_problem(f"cuda:{torch.cuda.device_count() + 3}")


@pytest.mark.parametrize("node", ["navigator", "speaker"])
def test_unavailable_device_is_a_clean_exit_with_the_reason(node: str, tiny_world, tmp_path) -> None:
    import torch

    if torch.cuda.is_available():
        pytest.skip("a CUDA device is available here")
    cmt = write_checkpoint(tmp_path / "cmt")
    command = [sys.executable, "-P", "-m", f"crossmap_ros.nodes.{node}", "--ros-args",
               "-p", "device:=cuda", "-p", f"checkpoint:={cmt}", "-p", f"world:={tiny_world}"]
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    result = subprocess.run(command, env=env, capture_output=True, text=True, timeout=120)
    assert result.returncode == 1, result.stderr
    assert f"[FATAL] {node}: device 'cuda' is not available" in result.stderr
    assert "Traceback" not in result.stderr


def test_launch_problems(tiny_world: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    cmt = write_checkpoint(tmp_path / "cmt")
    assert launch_problems(str(tiny_world), str(cmt)) == []
    monkeypatch.setenv("CROSSMAP_MODEL_DIR", str(tmp_path / "no_model"))  # nothing shipped there
    world_needed, checkpoint_needed = launch_problems("", "")
    assert world_needed == "world:=DIR is required (a world directory, e.g. from `crossmap world make`)"
    assert checkpoint_needed.startswith("checkpoint:=DIR is required: no shipped model in")
    shipped = tmp_path / "shipped"
    for part in ("cmt", "speaker"):
        (shipped / part).mkdir(parents=True)
        (shipped / part / "config.json").write_text("{}")
    monkeypatch.setenv("CROSSMAP_MODEL_DIR", str(shipped))
    assert launch_problems(str(tiny_world), "") == []  # an empty checkpoint is the shipped model
    (problem,) = launch_problems("/nonexistent", str(cmt))
    assert "'/nonexistent' is not a world directory" in problem
    (problem,) = launch_problems(str(tiny_world), str(tmp_path))
    assert "is not a checkpoint directory" in problem


def _ament_prefix_with(prefix: Path, package: str, executable: str | None) -> Path:
    """An ament prefix holding `package` (registered in the index) and, if named, its executable."""
    (prefix / "share" / "ament_index" / "resource_index" / "packages").mkdir(parents=True)
    (prefix / "share" / "ament_index" / "resource_index" / "packages" / package).write_text("")
    (prefix / "lib" / package).mkdir(parents=True)
    if executable:
        program = prefix / "lib" / package / executable
        program.write_text("#!/bin/sh\n")
        program.chmod(0o755)
    return prefix


def test_rviz_is_checked_before_any_node_starts(tiny_world: Path, tmp_path: Path,
                                                monkeypatch: pytest.MonkeyPatch) -> None:
    """rviz:=true without rviz2 is a launch problem (as a wrong world is), not a failure after the
    other nodes started (which left them running as orphans); found where launch_ros looks."""
    from crossmap_ros.nodes.launching import executable_problem, launch_flag

    cmt = write_checkpoint(tmp_path / "cmt")
    monkeypatch.setenv("AMENT_PREFIX_PATH", str(tmp_path / "empty_prefix"))
    (tmp_path / "empty_prefix").mkdir()
    assert launch_problems(str(tiny_world), str(cmt), "false") == []  # no RViz wanted: none needed
    (problem,) = launch_problems(str(tiny_world), str(cmt), "true")
    assert problem.startswith("rviz:=true needs RViz 2, but package 'rviz2' not found"), problem
    assert "install it (ros-jazzy-rviz2) or launch without rviz:=true" in problem
    (problem,) = launch_problems(str(tiny_world), str(cmt), "ture")
    assert problem == "rviz:='ture' is not a boolean (true or false)"

    without = _ament_prefix_with(tmp_path / "no_executable", "rviz2", None)
    monkeypatch.setenv("AMENT_PREFIX_PATH", str(without))
    assert f"has no executable 'rviz2' in {without / 'lib' / 'rviz2'}" in executable_problem("rviz2", "rviz2")
    installed = _ament_prefix_with(tmp_path / "installed", "rviz2", "rviz2")
    monkeypatch.setenv("AMENT_PREFIX_PATH", os.pathsep.join([str(installed), str(without)]))
    assert launch_problems(str(tiny_world), str(cmt), "True") == []
    monkeypatch.delenv("AMENT_PREFIX_PATH")
    assert "AMENT_PREFIX_PATH" in executable_problem("rviz2", "rviz2")
    assert [launch_flag("rviz", word) for word in ("true", "1", "YES", "false", "0", "")] == [
        True, True, True, False, False, False]


def _processes_mentioning(text: str) -> list[int]:
    """Pids of the processes whose command line contains `text`."""
    pids = []
    for entry in Path("/proc").iterdir():
        try:
            if entry.name.isdigit() and text in (entry / "cmdline").read_bytes().decode(errors="replace"):
                pids.append(int(entry.name))
        except OSError:  # ended meanwhile, or not ours to read
            continue
    return pids


def test_launch_with_rviz_but_no_rviz2_leaves_no_node_running(tiny_world: Path) -> None:
    """Where launch_ros and the package's executables are installed (a colcon build, sourced): the
    launch ends with 1 and no node process is left behind (they used to run on, orphaned)."""
    import signal
    import time

    pytest.importorskip("launch_ros", reason="launch_ros is not installed (PyPI has no ROS launch)")
    from launch import LaunchDescription, LaunchService
    from launch.actions import IncludeLaunchDescription
    from launch.launch_description_sources import PythonLaunchDescriptionSource

    from crossmap_ros.nodes.launching import executable_problem

    if not executable_problem("rviz2", "rviz2"):
        pytest.skip("rviz2 is installed here")
    missing = executable_problem("crossmap_ros", "map_server")
    if missing:
        pytest.skip(f"the nodes are not installed where launch_ros looks ({missing}): colcon build, then source")
    namespace = f"rviz_check_{os.getpid()}"  # names this test's node processes, if any start
    launch_file = Path(__file__).resolve().parents[1] / "launch" / "crossmap.launch.py"
    service = LaunchService()
    service.include_launch_description(LaunchDescription([IncludeLaunchDescription(
        PythonLaunchDescriptionSource(str(launch_file)),
        launch_arguments={"world": str(tiny_world), "rviz": "true", "namespace": namespace}.items())]))
    assert service.run() == 1
    time.sleep(2.0)  # a process spawned at the end of the launch would show by now
    orphans = _processes_mentioning(f"__ns:=/{namespace}")
    for pid in orphans:
        os.kill(pid, signal.SIGTERM)
    assert orphans == [], f"node processes left running after the failed launch: {orphans}"


def test_launch_with_a_missing_world_fails_before_any_node_starts() -> None:
    """Only where launch_ros is installed (a ROS install; PyPI has no launch)."""
    pytest.importorskip("launch_ros", reason="launch_ros is not installed (PyPI has no ROS launch)")
    from launch import LaunchDescription, LaunchService
    from launch.actions import IncludeLaunchDescription
    from launch.launch_description_sources import PythonLaunchDescriptionSource

    launch_file = Path(__file__).resolve().parents[1] / "launch" / "crossmap.launch.py"
    service = LaunchService()
    service.include_launch_description(LaunchDescription([IncludeLaunchDescription(
        PythonLaunchDescriptionSource(str(launch_file)),
        launch_arguments={"world": "/nonexistent", "checkpoint": "/nonexistent"}.items())]))
    assert service.run() == 1


def declared_defaults() -> dict[str, dict[str, object]]:
    """{node: {parameter: default}} read from each node's `declare(self, NAME, DEFAULT, ...)` calls.

    Read from the source (defaults evaluated in the node module's namespace), so no node has to
    start: the declarations are the one source of defaults, and these tests compare with them.
    """
    import ast
    import importlib
    import inspect

    declared: dict[str, dict[str, object]] = {}
    # Both map sources are topo_map_server: the simulated robot (map_server) and graph_localizer,
    # each on the shared part (topo_map); they are listed apart so neither hides the other.
    for node, module_names in (("topo_map_server", ("topo_map", "map_server", "goal_guard")),
                               ("navigator", ("navigator",)), ("speaker", ("speaker",)),
                               ("graph_localizer", ("topo_map", "graph_localizer")),
                               ("waypoint_bridge", ("waypoint_bridge", "goal_guard")), ("robot_sim", ("robot_sim",))):
        declared[node] = {}
        for module_name in module_names:
            module = importlib.import_module(f"crossmap_ros.nodes.{module_name}")
            calls = [call for call in ast.walk(ast.parse(inspect.getsource(module)))
                     if isinstance(call, ast.Call) and getattr(call.func, "id", None) in ("declare", "frame_parameter")
                     and len(call.args) >= 3]
            declared[node].update({
                ast.literal_eval(call.args[1]):
                    eval(compile(ast.Expression(call.args[2]), module.__file__, "eval"), vars(module))  # noqa: S307
                for call in calls})
    return declared


def test_the_shipped_parameter_file_repeats_no_declared_default() -> None:
    """config/crossmap.yaml holds only deliberate changes, in `/**` (a per-node section would beat -p)."""
    import yaml

    declared = declared_defaults()
    assert sum(len(parameters) for parameters in declared.values()) >= 29
    shipped = yaml.safe_load((Path(__file__).resolve().parents[1] / "config" / "crossmap.yaml").read_text())
    assert list(shipped) == ["/**"]
    for name, value in (shipped["/**"]["ros__parameters"] or {}).items():
        defaults = [parameters[name] for parameters in declared.values() if name in parameters]
        assert defaults, f"crossmap.yaml sets {name!r}, which no node declares"
        assert value not in defaults, f"crossmap.yaml repeats the declared default of {name!r}"


def test_name_parameters_default_to_the_shared_relative_names() -> None:
    """Publisher and subscriber of each stream default to the same name from nodes/names.py."""
    from crossmap_ros.nodes import names

    declared = declared_defaults()
    server, navigator, speaker = declared["topo_map_server"], declared["navigator"], declared["speaker"]
    assert server["panorama_topic"] == navigator["panorama_topic"] == names.PANORAMA
    assert server["waypoint_topic"] == navigator["waypoint_topic"] == names.WAYPOINT
    assert navigator["instruction_topic"] == names.INSTRUCTION
    assert navigator["edges_service"] == f"{names.MAP_SERVER}/{names.ADJACENT_EDGES}"
    assert server["active_goal_topic"] == f"{names.NAVIGATOR}/{names.ACTIVE_GOAL}"
    assert speaker["path_topic"] == f"{names.NAVIGATOR}/{names.NAVIGATED_PATH}"
    assert speaker["service_name"] == names.DESCRIBE_PATH
    bridge, sim = declared["waypoint_bridge"], declared["robot_sim"]
    assert bridge["waypoint_topic"] == names.WAYPOINT and bridge["active_goal_topic"] == server["active_goal_topic"]
    assert bridge["status_topic"] == navigator["waypoint_status_topic"] == names.WAYPOINT_STATUS
    assert bridge["goal_topic"] == sim["goal_topic"] == names.GOAL_POSE
    assert bridge["action_name"] == names.NAVIGATE_TO_POSE
    frames = ("map_frame", "odom_frame", "base_frame", "global_frame")
    for node in declared.values():  # REP 105 frame ids, the same default wherever declared
        for frame, default in (("map_frame", "map"), ("global_frame", "map"), ("odom_frame", "odom"),
                               ("base_frame", "base_link")):
            assert node.get(frame, default) == default, (frame, node.get(frame))
    assert sum(frame in node for node in declared.values() for frame in frames) >= 10
    spelled = [value for key, value in vars(names).items() if key.isupper() and isinstance(value, str)]
    assert len(spelled) >= 16 and not [value for value in spelled if value.startswith(("/", "~"))]  # relative


def test_names_live_only_in_the_names_module() -> None:
    """No node module or the client spells a topic, service or action name itself (node names are
    also module names, e.g. launching.py's `navigator`, so they are not checked)."""
    import ast

    from crossmap_ros.nodes import names

    spelled = {value for key, value in vars(names).items() if key.isupper() and isinstance(value, str)}
    spelled -= {names.MAP_SERVER, names.NAVIGATOR, names.SPEAKER, names.WAYPOINT_BRIDGE, names.ROBOT_SIM}
    spelled -= {names.ODOM}  # also REP 105's frame id "odom", a default of the odom_frame parameters
    nodes_dir = Path(names.__file__).parent
    for source in sorted(nodes_dir.glob("*.py")):
        if source.name == "names.py":
            continue
        literals = {node.value for node in ast.walk(ast.parse(source.read_text()))
                    if isinstance(node, ast.Constant) and isinstance(node.value, str)}
        assert not literals & spelled, f"{source.name} spells {sorted(literals & spelled)}: use nodes/names.py"
        assert not [text for text in literals if text.startswith("~/")], f"{source.name}: use names.private()"


def test_rviz_shows_the_servers_private_topics() -> None:
    from crossmap_ros.nodes import names

    rviz = (Path(__file__).resolve().parents[1] / "config" / "crossmap.rviz").read_text()
    for node, name in ((names.MAP_SERVER, names.MAP_MARKERS), (names.MAP_SERVER, names.POSE),
                       (names.MAP_SERVER, names.DRIVEN_PATH), (names.NAVIGATOR, names.INSTRUCTION_MARKER)):
        assert f"Value: {names.of_node(node, name)}\n" in rviz
