"""Write a trained CMT and its speaker as the compact pair that ships (model/compact.py, model/shipped.py).

OUT/cmt/      config.json (+ "storage"), model.safetensors without the frozen word table,
              trainer_state.json as training wrote it (ablation, max_steps, metrics), and step.onnx,
              the robot step for ONNX Runtime made from the exported weights (model/onnx_step.py)
OUT/speaker/  the same for the speaker; its trainer_state's cmt_sha256 is the digest of OUT/cmt's
              weights file, so the describer's check ties the pair together exactly as before
Both are reloaded and compared with the originals before the call returns.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Any

import torch
from safetensors.torch import save_file
from torch import nn

from .checkpoint import CheckpointError, load_model, load_trainer_state, save_checkpoint, weights_digest
from .cmt import CrossMapTransformer
from .compact import compact_state
from .config import INITIAL_O_A
from .lexicon import LEXICON_FILE
from .onnx_step import export_step_file
from .speaker import CrossMapSpeaker

MAX_REL_DIFF = {"float32": 0.0, "float16": 1e-3}
"""Largest weight difference accepted between an original and its reloaded export, relative to the
tensor's largest magnitude (fp16 keeps 11 significant bits: rounding is below 2**-11)."""


def write_compact(directory: Path, model: nn.Module, trainer_state: dict[str, Any] | None, dtype: str) -> Path:
    """A checkpoint folder in model/checkpoint.py's layout whose weights are stored compactly."""
    save_checkpoint(directory, model, trainer_state=trainer_state)
    weights, storage = compact_state(model, dtype)
    save_file(weights, str(directory / "model.safetensors"))
    meta = json.loads((directory / "config.json").read_text())
    meta["storage"] = storage
    meta["weights_sha256"] = weights_digest(directory)  # of the compact file, the one loaded
    (directory / "config.json").write_text(json.dumps(meta, indent=2) + "\n")
    return directory


def _check_roundtrip(original: nn.Module, directory: Path, dtype: str) -> None:
    """The export loads to the original's weights, up to the storage dtype's rounding."""
    reloaded = load_model(directory)
    theirs = reloaded.state_dict()
    for name, tensor in original.state_dict().items():
        if tensor.is_floating_point():
            if not tensor.numel():
                continue
            diff = float((tensor.float().cpu() - theirs[name]).abs().max())
            if diff > MAX_REL_DIFF[dtype] * max(1.0, float(tensor.abs().max())):
                raise CheckpointError(f"{directory}: tensor {name!r} differs by {diff:g} after export")
        elif not torch.equal(tensor.cpu(), theirs[name]):
            raise CheckpointError(f"{directory}: tensor {name!r} changed after export")


def export_pair(cmt_dir: Path, speaker_dir: Path, out: Path, dtype: str = "float16") -> tuple[Path, Path]:
    """Export the CMT in `cmt_dir` and the speaker in `speaker_dir` into `out` (cmt/, speaker/)."""
    cmt = load_model(cmt_dir)
    speaker = load_model(speaker_dir)
    if not isinstance(cmt, CrossMapTransformer):
        raise CheckpointError(f"{cmt_dir}: not a CMT checkpoint")
    if not isinstance(speaker, CrossMapSpeaker):
        raise CheckpointError(f"{speaker_dir}: not a speaker checkpoint")
    speaker_state = dict(load_trainer_state(speaker_dir) or {})
    expected = speaker_state.get("cmt_sha256")
    features = speaker_state.get("features", "cmt_o_a")
    if features == INITIAL_O_A:
        raise CheckpointError(f"{speaker_dir}: the speaker reads the o_a of a never-trained CMT (a study "
                              "control, not a shipped pair); export a speaker on cmt_o_a or raw_actions")
    reads_cmt = features == "cmt_o_a"  # a raw_actions speaker pairs with any CMT
    if reads_cmt and expected and expected != weights_digest(cmt_dir):
        raise CheckpointError(f"{speaker_dir}: the speaker learned the o_a of another CMT, not of {cmt_dir}")
    cmt_out = write_compact(Path(out) / "cmt", cmt, load_trainer_state(cmt_dir), dtype)
    if (Path(cmt_dir) / LEXICON_FILE).is_file():  # the words the robot reads misheard ones as
        shutil.copyfile(Path(cmt_dir) / LEXICON_FILE, cmt_out / LEXICON_FILE)
    # A re-export of exported weights keeps where they first came from (the training runs).
    origin = speaker_state.get("exported_from") or {"cmt": str(Path(cmt_dir).resolve()),
                                                    "speaker": str(Path(speaker_dir).resolve())}
    speaker_state.update({"cmt": "../cmt", "cmt_sha256": weights_digest(cmt_out), "exported_from": origin})
    speaker_out = write_compact(Path(out) / "speaker", speaker, speaker_state, dtype)
    _check_roundtrip(cmt, cmt_out, dtype)
    _check_roundtrip(speaker, speaker_out, dtype)
    export_step_file(load_model(cmt_out), cmt_out)  # from the weights as stored, so it matches what loads
    return cmt_out, speaker_out
