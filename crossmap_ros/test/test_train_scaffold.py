"""The run scaffold every training phase shares: TrainingWorld.load and RunFolder (issue 15, item 3)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from train_worlds import make_grid_world

from crossmap_ros.train.run_folder import RunFolder, saved_run
from crossmap_ros.train.training_world import TrainingWorld

LOGS = {"train.csv": ("update", "loss"), "eval.csv": ("update", "SR")}


def test_training_world_loads_the_chain_once(tmp_path: Path) -> None:
    world = make_grid_world(tmp_path / "w")
    setup = TrainingWorld.load(world, ("train",), "no_language", max_tokens=12,
                               optional_splits=("val_seen", "test"))
    assert sorted(setup.data) == ["train", "val_seen"]  # no test split in this world: skipped
    assert setup.tokenizer.max_tokens == 12 == setup.data["train"].input_ids.shape[1]
    assert setup.data["val_seen"].attention_mask.sum(axis=1).max() == 2  # no_language: CLS + SEP
    assert setup.tables.feature_dim > 0
    with pytest.raises(KeyError, match="no split 'test'"):
        TrainingWorld.load(world, ("test",))


def test_run_folder_fresh_start_resume_and_logs(tmp_path: Path) -> None:
    folder = RunFolder(tmp_path / "run", LOGS, "state.json")
    assert not folder.resumable(resume=True)  # nothing to resume yet; the folder now exists
    folder.write_run({"config": 1})
    logs = folder.open_logs()
    for update in (1, 2, 3):
        logs["train.csv"].append({"update": update, "loss": 0.5})
    with folder.replacing_last() as tmp:
        (tmp / "state.json").write_text("{}")
    assert folder.resumable(resume=True) and not folder.resumable(resume=False)
    assert saved_run(folder.out, resume=True) == {"config": 1} and saved_run(folder.out, resume=False) is None
    folder.truncate_logs(2)
    assert [r["update"] for r in folder.open_logs()["train.csv"].rows()] == ["1", "2"]
    folder.write_results({"SR": 1.0})
    folder.clear()  # a fresh start: its own run.json follows, no stale record or history in between
    assert sorted(p.name for p in folder.out.iterdir()) == ["last"]


def test_run_folder_keeps_the_old_state_when_a_checkpoint_fails(tmp_path: Path) -> None:
    folder = RunFolder(tmp_path, LOGS, "state.json")
    with folder.replacing_last() as tmp:
        (tmp / "state.json").write_text(json.dumps({"update": 1}))
    with pytest.raises(RuntimeError), folder.replacing_last() as tmp:
        (tmp / "state.json").write_text(json.dumps({"update": 2}))
        raise RuntimeError("killed mid-write")
    assert json.loads((folder.last / "state.json").read_text()) == {"update": 1}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["last"]
