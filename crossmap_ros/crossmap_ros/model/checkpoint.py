"""Checkpoints as safetensors + JSON only (no pickle, no torch.load), for models and for resume.

<dir>/config.json          {"format_version", "model_kind", "config", "view_dim", "tokenizer", "versions"}
<dir>/model.safetensors    the model's state_dict
<dir>/optimizer.safetensors + optimizer.json   optional: optimizer state tensors / everything else
<dir>/trainer_state.json   optional: whatever the trainer needs to resume (epoch, step, rng...)
"""

from __future__ import annotations

import hashlib
import json
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import Any

import torch
from safetensors.torch import load_file, save_file
from torch import nn

from .. import __version__
from .cmt import CrossMapTransformer
from .config import CMTConfig, Seq2SeqConfig, SpeakerConfig
from .language import TOKENIZER_NAME
from .seq2seq import Seq2SeqAgent
from .speaker import CrossMapSpeaker

FORMAT_VERSION = 1
MODEL_KINDS: dict[str, tuple[type[nn.Module], type]] = {
    "cmt": (CrossMapTransformer, CMTConfig),
    "seq2seq": (Seq2SeqAgent, Seq2SeqConfig),
    "speaker": (CrossMapSpeaker, SpeakerConfig),
}


class CheckpointError(ValueError):
    """A checkpoint that is missing, malformed, or does not match its config."""


def model_kind(model: nn.Module) -> str:
    for kind, (cls, _) in MODEL_KINDS.items():
        if type(model) is cls:
            return kind
    raise CheckpointError(f"unknown model class {type(model).__name__}; known: {list(MODEL_KINDS)}")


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
    """Write model (+ optional optimizer and trainer state) into `directory` (created)."""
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
    save_file(state, str(directory / "model.safetensors"))
    (directory / "config.json").write_text(json.dumps(meta, indent=2) + "\n")
    if optimizer is not None:
        tensors, rest = _flatten_optimizer(optimizer.state_dict())
        save_file(tensors, str(directory / "optimizer.safetensors"))
        (directory / "optimizer.json").write_text(json.dumps(rest, indent=2) + "\n")
    if trainer_state is not None:
        (directory / "trainer_state.json").write_text(json.dumps(trainer_state, indent=2) + "\n")
    return directory


def _require(path: Path) -> Path:
    if not path.parent.is_dir():
        raise CheckpointError(f"checkpoint directory not found: {path.parent}")
    if not path.is_file():
        raise CheckpointError(f"checkpoint file missing: {path}")
    return path


def read_config(directory: str | Path) -> tuple[str, Any, dict[str, Any]]:
    """(model kind, config object, the whole config.json) without touching the weights."""
    path = _require(Path(directory) / "config.json")
    try:
        meta = json.loads(path.read_text())
    except json.JSONDecodeError as err:
        raise CheckpointError(f"{path}: not valid JSON ({err})") from err
    kind = meta.get("model_kind")
    if kind not in MODEL_KINDS:
        raise CheckpointError(f"{path}: unknown model kind {kind!r}; known: {list(MODEL_KINDS)}")
    try:
        config = MODEL_KINDS[kind][1].from_dict(meta.get("config"))
    except (ValueError, TypeError) as err:
        raise CheckpointError(f"{path}: bad config: {err}") from err
    return kind, config, meta


def load_model(directory: str | Path, device: str | torch.device = "cpu") -> nn.Module:
    """Build the model from config.json and load model.safetensors; returned in eval mode."""
    directory = Path(directory)
    kind, config, _ = read_config(directory)
    model = MODEL_KINDS[kind][0](config, pretrained_words=False)
    weights = load_file(str(_require(directory / "model.safetensors")))
    _check_weights(model, weights, directory)
    model.load_state_dict(weights, strict=True)
    return model.to(device).eval()


def _check_weights(model: nn.Module, weights: dict[str, torch.Tensor], directory: Path) -> None:
    expected = model.state_dict()
    for name, tensor in expected.items():
        if name not in weights:
            raise CheckpointError(
                f"{directory}: weights lack tensor {name!r} (config expects {tuple(tensor.shape)})"
            )
        if weights[name].shape != tensor.shape:
            raise CheckpointError(
                f"{directory}: config does not match weights: tensor {name!r} has shape "
                f"{tuple(weights[name].shape)} in model.safetensors, config expects "
                f"{tuple(tensor.shape)}"
            )
    extra = sorted(set(weights) - set(expected))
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
    rest = json.loads(_require(directory / "optimizer.json").read_text())
    tensors = load_file(str(_require(directory / "optimizer.safetensors")), device=str(device))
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
    return json.loads(path.read_text()) if path.is_file() else None


def weights_digest(directory: str | Path) -> str:
    """sha256 of model.safetensors: ties a speaker to the exact CMT whose o_a it learned to read."""
    digest = hashlib.sha256()
    with _require(Path(directory) / "model.safetensors").open("rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            digest.update(chunk)
    return digest.hexdigest()
