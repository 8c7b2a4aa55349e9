"""`colcon build` of the repository as a ROS 2 workspace installs the nodes where `ros2 run` looks."""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
import sysconfig
from pathlib import Path

import pytest

from conftest import REPO_ROOT

NODE_EXECUTABLES = ("map_server", "topo_map_server", "navigator", "speaker", "bringup", "crossmap", "graph_localizer",
                    "waypoint_bridge", "robot_sim")
BASE_PATHS = [str(REPO_ROOT / "crossmap_interfaces"), str(REPO_ROOT / "crossmap_ros")]


def _colcon(verb: str, workspace: Path, *args: str) -> subprocess.CompletedProcess:
    """`python -m colcon` on this interpreter, as the README builds; the venv's prefix goes first on
    the prefix paths, after which a sourced /opt/ros/jazzy resolves.

    Never a `colcon` found on PATH: that one runs on whatever Python its shebang names (the system's
    /usr/bin/python3 on a ROS install), and colcon writes the package's console scripts for the
    Python it runs on, so they could not import this venv's packages (torch, networkx).
    """
    if importlib.util.find_spec("colcon_core") is None:
        pytest.fail(f"colcon is not importable from {sys.executable}; run scripts/setup.sh (or, on a ROS "
                    "install, use a venv made with --system-site-packages, as the README says)")
    env = dict(os.environ, **{name: os.pathsep.join(filter(None, [sys.prefix, os.environ.get(name)]))
                              for name in ("CMAKE_PREFIX_PATH", "AMENT_PREFIX_PATH")})
    command = [sys.executable, "-m", "colcon", verb, "--base-paths", *BASE_PATHS,
               "--build-base", str(workspace / "build"), "--install-base", str(workspace / "install"), *args]
    return subprocess.run(command, cwd=workspace, env=env, capture_output=True, text=True, timeout=600)


@pytest.fixture(scope="module")
def colcon_install(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Build both packages once with colcon into a temporary workspace and return its install/."""
    workspace = tmp_path_factory.mktemp("colcon_ws")
    result = _colcon("build", workspace, "--cmake-args", "-DBUILD_TESTING=OFF",
                     f"-DPython3_EXECUTABLE={sys.executable}")
    assert result.returncode == 0, f"colcon build failed:\n{result.stdout}\n{result.stderr}"
    return workspace / "install"


def test_colcon_test_runs_pytest(colcon_install: Path) -> None:
    """colcon picks pytest (not unittest, which finds 0 tests) and honours the package's config.

    One small test file stands for the suite (`--pytest-args` narrows it), so this stays quick.
    """
    workspace = colcon_install.parent
    result = _colcon("test", workspace, "--packages-select", "crossmap_ros", "--return-code-on-test-failure",
                     "--event-handlers", "console_direct+", "--pytest-args", "test/test_world_geometry.py")
    assert result.returncode == 0, f"colcon test failed:\n{result.stdout}\n{result.stderr}"
    assert (workspace / "build" / "crossmap_ros" / "pytest.xml").is_file()
    assert " passed" in result.stdout, result.stdout


def test_node_executables_are_installed_for_ros2_run(colcon_install: Path) -> None:
    lib_dir = colcon_install / "crossmap_ros" / "lib" / "crossmap_ros"
    for name in NODE_EXECUTABLES:
        executable = lib_dir / name
        assert executable.is_file(), f"{executable} missing; found {sorted(os.listdir(lib_dir))}"
        assert os.access(executable, os.X_OK), f"{executable} is not executable"


def test_share_files_and_ament_index_are_installed(colcon_install: Path) -> None:
    share = colcon_install / "crossmap_ros" / "share"
    assert (share / "crossmap_ros" / "package.xml").is_file()
    for shipped in ("config/crossmap.yaml", "config/crossmap.rviz", "launch/crossmap.launch.py"):
        assert (share / "crossmap_ros" / shipped).is_file(), shipped
    assert (share / "ament_index" / "resource_index" / "packages" / "crossmap_ros").is_file()
    interfaces_share = colcon_install / "crossmap_interfaces" / "share" / "crossmap_interfaces"
    assert (interfaces_share / "action" / "FollowInstruction.action").is_file()


def test_installed_console_script_runs_from_the_install_tree(colcon_install: Path) -> None:
    """The installed `crossmap` imports the package copy in install/, not the source tree."""
    pure = Path(sysconfig.get_paths()["purelib"]).relative_to(sys.prefix)
    site = colcon_install / "crossmap_ros" / pure
    env = dict(os.environ, PYTHONPATH=str(site))
    executable = colcon_install / "crossmap_ros" / "lib" / "crossmap_ros" / "crossmap"
    probe = subprocess.run(
        [sys.executable, "-c", "import crossmap_ros; print(crossmap_ros.__file__)"],
        env=env, capture_output=True, text=True, cwd="/", check=True,
    )
    assert str(site) in probe.stdout, probe.stdout
    result = subprocess.run([str(executable), "--version"], env=env, capture_output=True,
                            text=True, cwd="/", timeout=60)
    assert result.returncode == 0, result.stderr
    assert result.stdout.startswith("crossmap "), result.stdout


def test_installed_console_scripts_run_on_this_python(colcon_install: Path) -> None:
    """The scripts `ros2 run` starts name the interpreter colcon ran on (this venv's), the one that
    can import torch: a plain `colcon` on the system Python would name /usr/bin/python3 instead."""
    lib_dir = colcon_install / "crossmap_ros" / "lib" / "crossmap_ros"
    this_python = os.path.normpath(sys.executable)  # not resolved: a venv's python links to the system's
    for name in NODE_EXECUTABLES:
        shebang = (lib_dir / name).read_text().splitlines()[0]
        assert shebang.startswith("#!") and os.path.normpath(shebang[2:].strip()) == this_python, f"{name}: {shebang}"
