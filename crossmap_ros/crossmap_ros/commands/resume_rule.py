"""One `--resume` rule for every training phase (nav, DBT, speaker).

The run's recorded config is kept. A flag given on resume that names a config field is compared
with the recorded value: equal, it changes nothing; different, it is applied only if the field is
one of the few a resumed run may change (`MAY_CHANGE`), and refused by name otherwise, since it
would make the run two recipes. What changed is appended to run.json's "history", so the record
says which updates ran under which values. Torch-free (the CLI imports it before anything heavy).
"""

from __future__ import annotations

import dataclasses
import json
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any, TypeVar

from crossmap_ros.outputs import write_text_atomic
from crossmap_ros.train.run_folder import RUN_JSON

Config = TypeVar("Config")

MAY_CHANGE = ("updates", "epochs", "lr", "precision", "eval_every", "checkpoint_every")
"""Config fields a resumed run may change: its length, the learning rate from here on, the compute
precision of this machine, and how often it evaluates and checkpoints. Every other field is the
recipe."""

class ResumeConflict(ValueError):
    """A flag that would change a resumed run's recipe."""


def _same(given: Any, recorded: Any) -> bool:
    return json.loads(json.dumps(given)) == json.loads(json.dumps(recorded))  # tuples as lists, ints as floats


def apply_on_resume(config: Config, given: Mapping[str, Any], out: Path,
                    flags: Mapping[str, str] | None = None) -> tuple[Config, dict[str, list[Any]]]:
    """`config` (as recorded) with the allowed fields of `given` (field -> value the user gave)
    applied, and the changes {field: [recorded, new]}; ResumeConflict names the first flag that
    would change the recipe. `flags` maps a field to the flag a user typed for it (default
    --field-name)."""
    changes: dict[str, list[Any]] = {}
    for field, value in given.items():
        recorded = getattr(config, field)
        if value is None or _same(value, recorded):
            continue
        flag = (flags or {}).get(field, "--" + field.replace("_", "-"))
        if field in ("updates", "epochs") and getattr(config, "lr_decay", "none") != "none":
            raise ResumeConflict(
                f"{flag} {value!r}: the run in {out} decays its lr ({config.lr_decay}) to its end at "
                f"{field}={recorded!r}; another length would put the rest of the run on another curve "
                "(the lr jumps); start a new --out with the length it should have")
        if field not in MAY_CHANGE:
            raise ResumeConflict(
                f"{flag} {value!r}: the run in {out} was started with {field}={recorded!r}, and --resume keeps "
                f"its recipe (a resumed run may change only {', '.join(MAY_CHANGE)}); start a new --out for "
                "another recipe")
        changes[field] = [recorded, value]
    if changes:
        config = dataclasses.replace(config, **{field: new for field, (_, new) in changes.items()})
    return config, changes


def record_history(out: Path, changes: dict[str, list[Any]]) -> None:
    """Append one resume with its changes to run.json's "history" (nothing when nothing changed);
    the phase's loop keeps the history when it rewrites run.json (RunFolder.write_run)."""
    if not changes:
        return
    path = Path(out) / RUN_JSON
    run = json.loads(path.read_text())
    run.setdefault("history", []).append(
        {"resumed_utc": time.strftime("%Y-%m-%d %H:%M:%S", time.gmtime()), "changed": changes})
    write_text_atomic(path, json.dumps(run, indent=1))
