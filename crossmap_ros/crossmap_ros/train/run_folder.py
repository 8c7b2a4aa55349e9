"""A training run's output folder, laid out and resumed alike by the nav, DBT and speaker phases.

  run.json      what was trained (configs, world); a resumed run reads its config back from it
  <log>.csv     per-update and per-evaluation rows; on resume cut back to the checkpoint's update,
                so the files read as if the run had never stopped
  last/         the resumable state, swapped in whole (an interrupt leaves the previous one)
  results.json  the final scores

Torch-free: the CLI reads run.json through `saved_run` before anything heavy is imported.
"""

from __future__ import annotations

import contextlib
import json
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

from crossmap_ros.outputs import atomic_dir, write_text_atomic
from crossmap_ros.train.curves import CsvLog

RUN_JSON = "run.json"
RESULTS_JSON = "results.json"
LAST = "last"


def saved_run(out: Path, resume: bool) -> dict[str, Any] | None:
    """run.json of the run in `out` when `--resume` finds one there, else None (start afresh)."""
    path = Path(out) / RUN_JSON
    return json.loads(path.read_text()) if resume and path.is_file() else None


class RunFolder:
    """The folder `out` of one run; `logs` names each CSV log and its header, `state_file` the
    file in last/ whose presence means there is a state to resume."""

    def __init__(self, out: Path, logs: Mapping[str, tuple[str, ...]], state_file: str) -> None:
        self.out = Path(out)
        self.log_fields = dict(logs)
        self.state_file = state_file

    @property
    def last(self) -> Path:
        return self.out / LAST

    def resumable(self, resume: bool) -> bool:
        """Create the folder; True when `resume` is asked and last/ holds a state to resume."""
        self.out.mkdir(parents=True, exist_ok=True)
        return resume and (self.last / self.state_file).is_file()

    def clear(self) -> None:
        """Remove an earlier run's record, logs and results (a fresh start in a used folder)."""
        for name in (*self.log_fields, RESULTS_JSON, RUN_JSON):
            (self.out / name).unlink(missing_ok=True)

    def truncate_logs(self, update: int) -> None:
        """Drop the rows logged after `update`, the update of the state being resumed."""
        for name, fields in self.log_fields.items():
            if (self.out / name).exists():
                CsvLog(self.out / name, fields).truncate_after(update)

    def open_logs(self) -> dict[str, CsvLog]:
        """The CSV logs by file name, created with their headers where missing."""
        return {name: CsvLog(self.out / name, fields) for name, fields in self.log_fields.items()}

    def write_run(self, run: dict[str, Any]) -> None:
        """run.json; the "history" of resumes already recorded there (commands/resume_rule.py) is kept."""
        path = self.out / RUN_JSON
        history = json.loads(path.read_text()).get("history") if path.is_file() else None
        write_text_atomic(path, json.dumps({**run, **({"history": history} if history else {})}, indent=1))

    def write_results(self, results: dict[str, Any]) -> None:
        write_text_atomic(self.out / RESULTS_JSON, json.dumps(results, indent=1))

    @contextlib.contextmanager
    def replacing_last(self) -> Iterator[Path]:
        """An empty folder to write the resumable state into; it replaces last/ when the block ends."""
        with atomic_dir(self.last) as tmp:
            yield tmp
