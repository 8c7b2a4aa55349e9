"""Checkpoints as safetensors + JSON only (no pickle, no torch.load), for models and for resume.

<dir>/config.json          {"format_version", "model_kind", "config", "view_dim", "tokenizer", "versions",
                            "weights_sha256"}
<dir>/model.safetensors    the model's state_dict

Loading refuses, naming the file, weights whose sha256 differs from config.json's (bit rot, a
swapped or edited file; checkpoints written before the digest existed have none and skip this),
non-finite weights, and a config whose tensor shapes differ from the file's header: checked on
the meta device before the model is built, so an absurd config is refused instead of allocated.
<dir>/optimizer.safetensors + optimizer.json   optional: optimizer state tensors / everything else
<dir>/trainer_state.json   optional: whatever the trainer needs to resume (epoch, step, rng...)
"""

from __future__ import annotations

import errno
import hashlib
import json
import stat
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import Any

import torch
from safetensors import SafetensorError, safe_open
from safetensors.torch import load_file, save_file
from torch import nn

from .. import __version__
from ..outputs import OutputWriteError, atomic_file, write_text_atomic
from .compact import restore_weights
from .language import TOKENIZER_NAME
from .registry import MODEL_KINDS, kind_of

FORMAT_VERSION = 1


class CheckpointError(ValueError):
    """A checkpoint that is missing, malformed, or does not match its config."""


def model_kind(model: nn.Module) -> str:
    kind = kind_of(model)
    if kind is None:
        raise CheckpointError(f"unknown model class {type(model).__name__}; known: {list(MODEL_KINDS)}")
    return kind


def _versions() -> dict[str, str]:
    out = {"crossmap_ros": __version__, "torch": torch.__version__}
    try:
        out["safetensors"] = version("safetensors")
    except PackageNotFoundError:
        pass
    return out


def save_checkpoint(
    directory: str | Path,
    model: nn.Module,
    optimizer: torch.optim.Optimizer | None = None,
    trainer_state: dict[str, Any] | None = None,
) -> Path:
    """Write model (+ optional optimizer and trainer state) into `directory` (created).

    Each file is written under a temporary name and renamed, so none is ever torn; callers that
    need the folder as a whole swapped in write to a temporary folder (train/checkpointing.py).
    """
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    config = model.config  # type: ignore[attr-defined]
    meta = {
        "format_version": FORMAT_VERSION,
        "model_kind": model_kind(model),
        "config": config.to_dict(),
        "view_dim": getattr(config, "view_dim", None),
        "tokenizer": TOKENIZER_NAME,
        "versions": _versions(),
    }
    state = {k: v.detach().cpu().contiguous() for k, v in model.state_dict().items()}
    _save_tensors(state, directory / "model.safetensors")
    meta["weights_sha256"] = weights_digest(directory)
    write_text_atomic(directory / "config.json", json.dumps(meta, indent=2) + "\n")
    if optimizer is not None:
        tensors, rest = _flatten_optimizer(optimizer.state_dict())
        _save_tensors(tensors, directory / "optimizer.safetensors")
        write_text_atomic(directory / "optimizer.json", json.dumps(rest, indent=2) + "\n")
    if trainer_state is not None:
        write_text_atomic(directory / "trainer_state.json", json.dumps(trainer_state, indent=2) + "\n")
    return directory


def _save_tensors(tensors: dict[str, torch.Tensor], path: Path) -> None:
    with atomic_file(path) as tmp:
        try:
            save_file(tensors, str(tmp))
        except SafetensorError as err:  # its I/O errors (a full disk ...) name no file
            raise OutputWriteError(errno.EIO, f"cannot write {path}: {err}") from err


def _require(path: Path) -> Path:
    """`path` as a readable regular file, else a CheckpointError saying which and why.

    Opened here because safetensors reports every failure to open (permission denied
    included) as "No such file or directory".
    """
    try:
        mode = path.stat().st_mode
    except FileNotFoundError:
        if not path.parent.is_dir():
            raise CheckpointError(f"checkpoint directory not found: {path.parent}") from None
        raise CheckpointError(f"checkpoint file missing: {path}") from None
    except OSError as err:
        raise _unreadable(path, err) from None
    if not stat.S_ISREG(mode):
        raise CheckpointError(f"{path}: not a regular file (a folder or device where the checkpoint file should be)")
    try:
        with path.open("rb"):
            pass
    except OSError as err:
        raise _unreadable(path, err) from None
    return path


def _unreadable(path: Path, err: OSError) -> CheckpointError:
    if isinstance(err, PermissionError):
        return CheckpointError(f"{path}: unreadable (permission denied)")
    return CheckpointError(f"{path}: unreadable ({err.strerror or err})")


def read_json(path: Path) -> Any:
    """A checkpoint JSON file, with truncation, bad encoding and I/O errors naming the file."""
    try:
        return json.loads(_require(path).read_bytes())
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise CheckpointError(f"{path}: not valid JSON (truncated or corrupt?): {err}") from None
    except OSError as err:
        raise _unreadable(path, err) from None


def _load_tensors(path: Path, device: str = "cpu") -> dict[str, torch.Tensor]:
    """A safetensors file, with a torn or corrupt file reported by name instead of a bare SafetensorError."""
    try:
        return load_file(str(_require(path)), device=device)
    except SafetensorError as err:
        raise CheckpointError(f"{path}: not a valid safetensors file (truncated or corrupt?): {err}") from None
    except OSError as err:
        raise _unreadable(path, err) from None


def read_config(directory: str | Path) -> tuple[str, Any, dict[str, Any]]:
    """(model kind, config object, the whole config.json) without touching the weights."""
    path = Path(directory) / "config.json"
    meta = read_json(path)
    if not isinstance(meta, dict):
        raise CheckpointError(f"{path}: expected a JSON object, got {type(meta).__name__}")
    kind = meta.get("model_kind")
    if kind not in MODEL_KINDS:
        raise CheckpointError(f"{path}: unknown model kind {kind!r}; known: {list(MODEL_KINDS)}")
    try:
        config = MODEL_KINDS[kind].config_class.from_dict(meta.get("config"))
    except (ValueError, TypeError) as err:
        raise CheckpointError(f"{path}: bad config: {err}") from err
    return kind, config, meta


def load_model(directory: str | Path, device: str | torch.device = "cpu") -> nn.Module:
    """Build the model from config.json and load model.safetensors; returned in eval mode.

    The config's tensor shapes are checked against the weights file's header first, on a model
    built on the meta device (no memory), so a config that does not fit is refused by name.
    """
    directory = Path(directory)
    kind, config, meta = read_config(directory)
    model_class = MODEL_KINDS[kind].model_class
    try:
        with torch.device("meta"):
            skeleton = model_class(config, pretrained_words=False)
    except (ValueError, TypeError, RuntimeError) as err:
        raise CheckpointError(f"{directory / 'config.json'}: bad config: cannot build the model: {err}") from None
    _check_header(skeleton, directory, meta)
    model = model_class(config, pretrained_words=False)
    return _fill(model, directory, meta).to(device).eval()


def load_weights(directory: str | Path, model: nn.Module) -> nn.Module:
    """Load a checkpoint's weights into an existing model of the same kind (resume), in place and on
    the model's device, without building a second model; CheckpointError when they do not fit."""
    directory = Path(directory)
    kind, _, meta = read_config(directory)
    if kind != model_kind(model):
        raise CheckpointError(f"{directory}: holds a {kind!r} model, not a {model_kind(model)!r} one")
    _check_header(model, directory, meta)
    return _fill(model, directory, meta)


def _fill(model: nn.Module, directory: Path, meta: dict[str, Any]) -> nn.Module:
    """model.safetensors of `directory` (config.json already read as `meta`) into `model`."""
    path = directory / "model.safetensors"
    _check_digest(path, meta)
    weights = _load_tensors(path)
    weights = restore_weights(meta, weights, str(directory))  # compact (shipped) checkpoints
    _check_shapes({name: tuple(t.shape) for name, t in model.state_dict().items()},
                  {name: tuple(t.shape) for name, t in weights.items()}, directory)
    for name, tensor in weights.items():
        if tensor.is_floating_point() and not bool(torch.isfinite(tensor).all()):
            raise CheckpointError(f"{path}: tensor {name!r} holds NaN or inf weights (a diverged or corrupt model)")
    model.load_state_dict(weights, strict=True)
    return model


def _check_digest(path: Path, meta: dict[str, Any]) -> None:
    expected = meta.get("weights_sha256")
    if expected is not None and expected != weights_digest(path.parent):
        raise CheckpointError(f"{path}: sha256 differs from the weights_sha256 in config.json "
                              "(the file was changed or corrupted after it was saved)")


def _check_header(model: nn.Module, directory: Path, meta: dict[str, Any]) -> None:
    """The weights file's header (names and shapes, no data read) against the model's tensors."""
    path = _require(directory / "model.safetensors")
    try:
        with safe_open(str(path), framework="pt") as f:
            found = {name: tuple(f.get_slice(name).get_shape()) for name in f.keys()}
    except SafetensorError as err:
        raise CheckpointError(f"{path}: not a valid safetensors file (truncated or corrupt?): {err}") from None
    except OSError as err:
        raise _unreadable(path, err) from None
    expected = {name: tuple(t.shape) for name, t in model.state_dict().items()}
    for name in meta.get("storage", {}).get("rebuilt", {}):  # compact checkpoints rebuild these
        if name in expected:
            found.setdefault(name, expected[name])
    _check_shapes(expected, found, directory)


def _check_shapes(expected: dict[str, tuple[int, ...]], found: dict[str, tuple[int, ...]], directory: Path) -> None:
    for name, shape in expected.items():
        if name not in found:
            raise CheckpointError(f"{directory}: weights lack tensor {name!r} (config expects {shape})")
        if found[name] != shape:
            raise CheckpointError(
                f"{directory}: config does not match weights: tensor {name!r} has shape "
                f"{found[name]} in model.safetensors, config expects {shape}"
            )
    extra = sorted(set(found) - set(expected))
    if extra:
        raise CheckpointError(f"{directory}: weights have unexpected tensor {extra[0]!r}")


def _flatten_optimizer(state: dict[str, Any]) -> tuple[dict[str, torch.Tensor], dict[str, Any]]:
    """Tensors go to safetensors as 'state.<param>.<name>'; numbers and groups go to JSON."""
    tensors: dict[str, torch.Tensor] = {}
    rest: dict[str, Any] = {"param_groups": state["param_groups"], "state": {}}
    for pid, entries in state["state"].items():
        rest["state"][str(pid)] = {}
        for name, value in entries.items():
            if isinstance(value, torch.Tensor):
                key = f"state.{pid}.{name}"
                tensors[key] = value.detach().cpu().contiguous()
                rest["state"][str(pid)][name] = {"tensor": key}
            else:
                rest["state"][str(pid)][name] = value
    return tensors, rest


def load_optimizer_state(
    directory: str | Path, optimizer: torch.optim.Optimizer, device: str | torch.device = "cpu"
) -> None:
    """Restore an optimizer saved by `save_checkpoint` (same parameters, same order)."""
    directory = Path(directory)
    rest = read_json(directory / "optimizer.json")
    tensors = _load_tensors(directory / "optimizer.safetensors", str(device))
    state = {
        int(pid): {
            name: tensors[v["tensor"]] if isinstance(v, dict) and "tensor" in v else v
            for name, v in entries.items()
        }
        for pid, entries in rest["state"].items()
    }
    groups = [  # JSON turned tuple hyper-parameters (betas, ...) into lists
        {k: tuple(v) if isinstance(v, list) and k != "params" else v for k, v in g.items()}
        for g in rest["param_groups"]
    ]
    try:
        optimizer.load_state_dict({"state": state, "param_groups": groups})
    except ValueError as err:
        raise CheckpointError(f"{directory}: optimizer state does not fit: {err}") from err


def load_trainer_state(directory: str | Path) -> dict[str, Any] | None:
    """trainer_state.json, or None when the checkpoint has none."""
    path = Path(directory) / "trainer_state.json"
    _require(Path(directory) / "config.json")
    return read_json(path) if path.exists() else None


def weights_digest(directory: str | Path) -> str:
    """sha256 of model.safetensors: ties a speaker to the exact CMT whose o_a it learned to read."""
    path = _require(Path(directory) / "model.safetensors")
    digest = hashlib.sha256()
    try:
        with path.open("rb") as f:
            for chunk in iter(lambda: f.read(1 << 20), b""):
                digest.update(chunk)
    except OSError as err:
        raise _unreadable(path, err) from None
    return digest.hexdigest()
