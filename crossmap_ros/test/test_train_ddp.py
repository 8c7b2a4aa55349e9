"""DDP smoke: `crossmap train --nproc 2` relaunches itself under torchrun (gloo); two CPU processes
train a few updates and rank 0 writes the run.

Run from the repository root, whose crossmap_ros/ folder (the ROS package) shadows the Python
package for `python -m` children unless they run with PYTHONSAFEPATH=1.
"""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
from pathlib import Path

from train_worlds import make_grid_world

REPO_ROOT = Path(__file__).resolve().parents[2]


def _crossmap() -> list[str]:
    """The installed console script (as a user runs it), else the module."""
    script = Path(sys.executable).with_name("crossmap")
    return [str(script)] if script.is_file() else [sys.executable, "-m", "crossmap_ros.cli"]


def test_two_process_training(tmp_path: Path) -> None:
    world = make_grid_world(tmp_path / "world")
    out = tmp_path / "run"
    cmd = [*_crossmap(), "train", "--nproc", "2", "--world", str(world), "--out", str(out), "--config", "tiny",
           "--updates", "6", "--pretrain-updates", "3", "--checkpoint-every", "3", "--no-progress",
           "--finetune-teacher-weight", "1.0"]
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=180, env=env, cwd=REPO_ROOT)
    assert proc.returncode == 0, proc.stderr[-3000:]
    run = json.loads((out / "run.json").read_text())
    assert run["world_size"] == 2
    with (out / "train.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert [int(r["update"]) for r in rows] == list(range(1, 7))
    assert {r["phase"] for r in rows} == {"pretrain", "finetune"}
    assert (out / "last" / "rng_rank1.json").is_file()
    assert json.loads((out / "results.json").read_text())["world_size"] == 2
