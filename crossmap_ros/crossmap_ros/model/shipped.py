"""Where the shipped (default) navigator and speaker live, for everything run without --checkpoint.

The model ships inside the Python package, `crossmap_ros/weights/embedded/`: `cmt/` (the CMT),
`speaker/` (the CrossMap Speaker that reads that CMT's o_a) and `MODEL.md` (the model card), as
compact checkpoints (model/compact.py). pip and colcon install it as package data, so the path is
the same for a source checkout, an editable install and a ROS workspace. `CROSSMAP_MODEL_DIR`
points the same lookups at another exported folder (tests, or a user's own export).
"""

from __future__ import annotations

import os
from pathlib import Path

ENV_VAR = "CROSSMAP_MODEL_DIR"
PACKAGE_MODEL_DIR = Path(__file__).resolve().parents[1] / "weights" / "embedded"
EXPORT_HINT = ("train one (`crossmap train`, `crossmap train --phase speaker`) and export it with "
               "`crossmap export-model --checkpoint RUN/best --speaker SPEAKER_RUN/speaker "
               "--world artifacts/world --out crossmap_ros/crossmap_ros/weights/embedded`, or pass a "
               "checkpoint explicitly")


class ShippedModelMissing(FileNotFoundError):
    """No shipped model is installed where it was looked for; the message says what to do."""


def shipped_model_dir() -> Path:
    """The folder of the shipped model ($CROSSMAP_MODEL_DIR, else the package's weights/embedded)."""
    override = os.environ.get(ENV_VAR)
    folder = Path(override).expanduser() if override else PACKAGE_MODEL_DIR
    missing = [f"{part}/config.json" for part in ("cmt", "speaker") if not (folder / part / "config.json").is_file()]
    if missing:
        where = f"${ENV_VAR}={override}" if override else str(folder)
        raise ShippedModelMissing(f"no shipped model in {where} (missing {', '.join(missing)}): {EXPORT_HINT}")
    return folder


def default_checkpoint() -> Path:
    """The shipped CMT checkpoint folder."""
    return shipped_model_dir() / "cmt"


def default_speaker() -> Path:
    """The shipped speaker checkpoint folder (it reads the o_a of `default_checkpoint()`)."""
    return shipped_model_dir() / "speaker"


def resolve_checkpoints(cmt: str | Path | None, speaker: str | Path | None = None) -> tuple[Path, Path | None]:
    """(CMT, speaker) folders: the shipped pair when no CMT is given, else the given ones
    (speaker None: the describer's default, CMT/speaker)."""
    if not cmt:
        return default_checkpoint(), Path(speaker) if speaker else default_speaker()
    return Path(cmt), Path(speaker) if speaker else None


STALE_CHECK_SPLIT = "val_unseen"
STALE_CHECK_COUNT = 200
STALE_CHECK_RULE = ("instructions floor(i * N / 200), i = 0..199, of the N val_unseen instructions "
                    "in file order (every path's instructions in turn; all of them when N < 200)")


def stale_check_rows(n: int, count: int = STALE_CHECK_COUNT) -> list[int]:
    """The fixed instruction rows the shipped model is re-scored on (evenly spread, see the rule)."""
    count = min(count, n)
    return [i * n // count for i in range(count)]
