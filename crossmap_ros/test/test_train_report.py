"""Results tables from run folders: same-time / same-updates marks read the periodic evaluations."""

from __future__ import annotations

from pathlib import Path

from crossmap_ros.train.curves import EVAL_FIELDS, CsvLog
from crossmap_ros.train.report import curve_at


def _run(tmp_path: Path, name: str, evals: list[tuple[int, float, float]]) -> Path:
    run = tmp_path / name
    run.mkdir()
    log = CsvLog(run / "eval.csv", EVAL_FIELDS)
    for update, seconds, sr in evals:
        for split in ("val_seen", "val_unseen"):
            log.append({"update": update, "split": split, "train_seconds": seconds,
                        "SR": sr if split == "val_unseen" else 0.0})
    return run


def test_curve_at_takes_the_last_evaluation_before_each_mark(tmp_path: Path) -> None:
    run = _run(tmp_path, "r", [(200, 300.0, 0.2), (400, 600.0, 0.4), (600, 900.0, 0.5)])
    assert curve_at(run, [4, 10, 14.9, 15], "minutes") == ["-", "0.400 (u400)", "0.400 (u400)", "0.500 (u600)"]
    assert curve_at(run, [200, 599, 601], "updates") == ["0.200 (u200)", "0.400 (u400)", "-"]
