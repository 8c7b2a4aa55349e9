"""`crossmap bench`: runs a script of the source tree's bench/ with this interpreter, or says why not."""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

import pytest

from crossmap_ros.cli import main
from crossmap_ros.commands import bench

ECHO = """\"\"\"Echo: writes what it was started with.\"\"\"
import json, os, sys
from pathlib import Path
Path(sys.argv[1]).write_text(json.dumps({"argv": sys.argv[2:], "python": sys.executable, "cwd": os.getcwd()}))
sys.exit(3)
"""


@pytest.fixture
def fake_bench(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    folder = tmp_path / "bench"
    folder.mkdir()
    (folder / "bench_echo.py").write_text(ECHO)
    (folder / "killed.py").write_text("import os, signal\nos.kill(os.getpid(), signal.SIGTERM)\n")
    monkeypatch.setattr(bench, "BENCH_DIR", folder)
    return folder


def test_lists_the_repository_benchmarks(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["bench"]) == 0
    listing = dict(line.split(maxsplit=1) for line in capsys.readouterr().out.splitlines())
    assert {"model", "nodes", "reliability", "profile_update"} <= set(listing)
    assert listing["model"].startswith("Benchmark of the CMT")


def test_arguments_go_to_the_script_unchanged(fake_bench: Path, tmp_path: Path,
                                              monkeypatch: pytest.MonkeyPatch) -> None:
    """Options the benchmark knows (even --help-like ones) are its own; exit code and cwd are kept."""
    out = tmp_path / "echo.json"
    monkeypatch.chdir(tmp_path)
    assert main(["bench", "echo", str(out), "--json", "--configs", "small", "-h"]) == 3
    seen = json.loads(out.read_text())
    assert seen["argv"] == ["--json", "--configs", "small", "-h"] and seen["cwd"] == str(tmp_path)
    assert os.path.samefile(seen["python"], sys.executable)


def test_a_benchmark_killed_by_a_signal_exits_128_plus_it(fake_bench: Path) -> None:
    assert main(["bench", "killed"]) == 128 + 15


def test_unknown_name_lists_the_benchmarks(fake_bench: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["bench", "nope"]) == 2
    error = capsys.readouterr().err
    assert "no benchmark 'nope'" in error and "(have: echo, killed)" in error


def test_without_the_source_tree_it_says_so(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.setattr(bench, "BENCH_DIR", tmp_path / "site-packages" / "bench")
    assert main(["bench", "model"]) == 2
    error = capsys.readouterr().err
    assert f"no bench/ folder at {tmp_path / 'site-packages' / 'bench'}" in error
    assert "not installed with the package" in error and "source checkout" in error


def test_the_cheapest_benchmark_runs(capfd: pytest.CaptureFixture[str]) -> None:
    """bench_model at its smallest (about 7 s on 2 cores): the real scripts run through the command."""
    arguments = ["--configs", "small", "--updates", "1", "--episodes", "1", "--batch", "2", "--steps", "2"]
    assert main(["bench", "model", *arguments, "--json"]) == 0
    report = json.loads(capfd.readouterr().out)
    assert report["inputs"]["batch"] == 2 and "small" in report["train_eps"]
