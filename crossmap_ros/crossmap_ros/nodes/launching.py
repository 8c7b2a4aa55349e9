"""Start node processes without ros2 launch (not on PyPI): for the demo, bench and tests; and the
checks that launch/crossmap.launch.py runs before it starts any node.

Each node runs as `python -m crossmap_ros.nodes.<name> --ros-args ...` in its own process group,
so stopping it (SIGTERM to the group, SIGKILL after a grace period) also stops anything it spawned
and never touches other processes. The environment is inherited, after forcing localhost-only
discovery.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import tempfile
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import IO

ParamValue = str | int | float | bool
NODE_NAMES = ("map_server", "navigator", "speaker", "bringup", "graph_localizer", "waypoint_bridge", "robot_sim")
# -P: keep the working directory off sys.path; run from the repository root, the `crossmap_ros/`
# package folder there would otherwise shadow the installed Python package.
_SAFE_PATH = ["-P"] if sys.version_info >= (3, 11) else []


def ros_args(params_files: Sequence[str | Path] = (), log_level: str | None = None,
             namespace: str | None = None) -> list[str]:
    """`--ros-args` for a node: parameter files (later ones override earlier), namespace, log level."""
    args = ["--ros-args"]
    if namespace:
        args += ["-r", f"__ns:={namespace}"]
    for path in params_files:
        args += ["--params-file", str(path)]
    if log_level:
        args += ["--log-level", log_level]
    return args


def write_overrides(path: str | Path, params: Mapping[str, ParamValue]) -> Path:
    """A parameter file giving `params` to every node (`/**`), as `-p` would, typed by YAML.

    Passed after the other files, it overrides them as `-p` does: the shipped config has `/**` only.
    Parameters a node does not declare are ignored by it, so one file serves every node.
    """
    import yaml

    path = Path(path)
    path.write_text(yaml.safe_dump({"/**": {"ros__parameters": dict(params)}}, sort_keys=False))
    return path


TRUE_WORDS = ("true", "1", "yes", "on")
FALSE_WORDS = ("false", "0", "no", "off", "")


def launch_flag(name: str, value: str) -> bool:
    """A launch argument read as a boolean; ValueError naming it for a value that is neither."""
    word = value.strip().lower()
    if word in TRUE_WORDS:
        return True
    if word in FALSE_WORDS:
        return False
    raise ValueError(f"{name}:={value!r} is not a boolean (true or false)")


def executable_problem(package: str, executable: str) -> str:
    """Why `ros2 launch` could not start `executable` of `package` ("" when it can).

    Found the way launch_ros's ExecutableInPackage finds it (the package's prefix in the ament
    index, then lib/<package>/), so a missing package is known before any node starts.
    """
    from ament_index_python.packages import PackageNotFoundError, get_package_prefix

    try:
        prefix = get_package_prefix(package)
    except (PackageNotFoundError, OSError) as missing:  # OSError: AMENT_PREFIX_PATH unset
        return f"package {package!r} not found ({missing})"
    libexec = Path(prefix) / "lib" / package
    if shutil.which(executable, path=str(libexec)) is None:
        return f"package {package!r} at {prefix} has no executable {executable!r} in {libexec}"
    return ""


def launch_problems(world: str, checkpoint: str, rviz: str = "false") -> list[str]:
    """Why a launch with this world, CMT checkpoint and rviz argument cannot work (empty when it can).

    Checked before any node starts, so a wrong path or a missing RViz fails the whole launch with
    its reason instead of leaving some nodes running. An empty checkpoint means the shipped model.
    """
    from crossmap_ros.model.shipped import ShippedModelMissing, shipped_model_dir

    problems = []
    if not world:
        problems.append("world:=DIR is required (a world directory, e.g. from `crossmap world make`)")
    elif not (Path(world).expanduser() / "world.json").is_file():
        problems.append(f"world {world!r} is not a world directory (no world.json)")
    if not checkpoint:
        try:
            shipped_model_dir()
        except ShippedModelMissing as missing:
            problems.append(f"checkpoint:=DIR is required: {missing}")
    elif not (Path(checkpoint).expanduser() / "config.json").is_file():
        problems.append(f"checkpoint {checkpoint!r} is not a checkpoint directory (no config.json)")
    try:
        wants_rviz = launch_flag("rviz", rviz)
    except ValueError as error:
        problems.append(str(error))
    else:
        missing = executable_problem("rviz2", "rviz2") if wants_rviz else ""
        if missing:
            problems.append(f"rviz:=true needs RViz 2, but {missing}: install it (ros-jazzy-rviz2) "
                            "or launch without rviz:=true")
    return problems


ROBOT_MODES = {
    "waypoint": "map_server's simulated robot drives each waypoint itself (instantly, or at speed_mps)",
    "sim": "poses and tf: graph_localizer + waypoint_bridge (topic) + robot_sim, a kinematic robot",
    "nav2": "a robot with Nav2: graph_localizer + waypoint_bridge (nav2); tf and motion are the robot's",
}
ROBOT_ARRIVAL_TIMEOUT_S = 90.0
"""The navigator's arrival_timeout_s where a bridge drives: longer than the bridge's own waypoint
timeout (60 s), so a waypoint that cannot be reached ends the run with the bridge's reason."""


def robot_problems(robot: str) -> list[str]:
    """Why `robot:=` cannot work here (empty when it can), checked before any node starts."""
    if robot not in ROBOT_MODES:
        return [f"robot:={robot} is not one of {', '.join(ROBOT_MODES)}"]
    if robot == "nav2":
        import importlib.util

        if importlib.util.find_spec("nav2_msgs") is None:
            return ["robot:=nav2 needs the nav2_msgs package (nav2_msgs/action/NavigateToPose), which is not "
                    "importable here: source a ROS 2 Jazzy install with Nav2 (apt install ros-jazzy-nav2-msgs), "
                    "or use robot:=sim"]
    return []


def robot_nodes(robot: str) -> list[tuple[str, dict[str, ParamValue]]]:
    """(node module, its parameters for this robot mode) of every node the mode starts, the
    navigator and the speaker included, in start order (the map source first)."""
    if robot == "waypoint":
        return [("map_server", {}), ("navigator", {}), ("speaker", {})]
    driven = {"arrival_timeout_s": ROBOT_ARRIVAL_TIMEOUT_S}
    if robot == "sim":
        return [("graph_localizer", {"initial_pose_at_start": True, "use_height": True}), ("robot_sim", {}),
                ("waypoint_bridge", {"mode": "topic"}), ("navigator", driven), ("speaker", {})]
    if robot == "nav2":
        return [("graph_localizer", {}), ("waypoint_bridge", {"mode": "nav2"}), ("navigator", driven),
                ("speaker", {})]
    raise ValueError(robot_problems(robot)[0])


class NodeProcess:
    """One node in its own process group; `stop()` is idempotent and safe after a crash."""

    def __init__(self, name: str, params: Mapping[str, ParamValue] | None = None,
                 params_file: str | Path | None = None, log_path: str | Path | None = None,
                 log_level: str | None = None, namespace: str | None = None) -> None:
        if name not in NODE_NAMES:
            raise ValueError(f"unknown node {name!r}; expected one of {NODE_NAMES}")
        self.name = name
        self.log_path = Path(log_path) if log_path is not None else None
        env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", PYTHONUNBUFFERED="1")
        self._log: IO[bytes] | None = open(self.log_path, "wb") if self.log_path else None
        files = [params_file] if params_file is not None else []
        self._overrides: Path | None = None
        if params:
            handle, temp = tempfile.mkstemp(prefix=f"{name}-", suffix=".params.yaml")
            os.close(handle)
            self._overrides = write_overrides(temp, params)
            files.append(self._overrides)
        command = [sys.executable, *_SAFE_PATH, "-m", f"crossmap_ros.nodes.{name}",
                   *ros_args(files, log_level, namespace)]
        self.process = subprocess.Popen(
            command, env=env, start_new_session=True,
            stdout=self._log or subprocess.DEVNULL, stderr=subprocess.STDOUT,
        )

    @property
    def running(self) -> bool:
        return self.process.poll() is None

    def log_text(self) -> str:
        """What the node has logged so far (empty without a log file)."""
        if self.log_path is None or not self.log_path.exists():
            return ""
        return self.log_path.read_text(errors="replace")

    def stop(self, timeout_s: float = 10.0) -> int:
        """SIGTERM the process group, wait, SIGKILL if it lingers; returns the exit code."""
        if self.running:
            _signal_group(self.process.pid, signal.SIGTERM)
            try:
                self.process.wait(timeout=timeout_s)
            except subprocess.TimeoutExpired:
                _signal_group(self.process.pid, signal.SIGKILL)
                self.process.wait()
        if self._log is not None:
            self._log.close()
            self._log = None
        if self._overrides is not None:
            self._overrides.unlink(missing_ok=True)
            self._overrides = None
        return self.process.returncode

    def __enter__(self) -> NodeProcess:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()


def _signal_group(pid: int, sig: signal.Signals) -> None:
    try:
        os.killpg(pid, sig)
    except ProcessLookupError:
        pass
