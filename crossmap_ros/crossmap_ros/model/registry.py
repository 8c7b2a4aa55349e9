"""Every model kind, one line each: its config class, its module class, and whether it navigates.

Checkpoints (model_kind in config.json), the trainer's `--model` choices and presets, and the
policy loader all read this table, so adding a model is its module, its config class and one line
here. Torch-free at import (the model classes are imported on first use), so train/config.py and
the CLI parsers can list the kinds without loading torch.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from importlib import import_module
from typing import TYPE_CHECKING, Any

from .config import CMTConfig, Seq2SeqConfig, SpeakerConfig

if TYPE_CHECKING:
    from torch import nn


@dataclass(frozen=True)
class ModelKind:
    """One kind of model: how to build it from its config, and what it is for."""

    config_class: type
    model_path: str
    """"module:Class", imported when first built."""
    navigates: bool
    """Follows instructions (satisfies model/interface.NavigationModel); the others only describe."""
    tiny: dict[str, Any] = field(default_factory=dict)
    """Fields over the `small` preset that make the test-sized (`tiny`) model."""

    @property
    def model_class(self) -> type[nn.Module]:
        module, _, name = self.model_path.partition(":")
        return getattr(import_module(module), name)


MODEL_KINDS: dict[str, ModelKind] = {
    "cmt": ModelKind(CMTConfig, "crossmap_ros.model.cmt:CrossMapTransformer", True,
                     {"hidden": 32, "heads": 2, "ff_dim": 64, "layers": 1}),
    "seq2seq": ModelKind(Seq2SeqConfig, "crossmap_ros.model.seq2seq:Seq2SeqAgent", True, {"hidden": 32}),
    "speaker": ModelKind(SpeakerConfig, "crossmap_ros.model.speaker:CrossMapSpeaker", False),
}
NAVIGATION_KINDS = tuple(name for name, kind in MODEL_KINDS.items() if kind.navigates)


def kind_of(model: nn.Module) -> str | None:
    """The registered kind of `model` (its exact class), or None."""
    for name, kind in MODEL_KINDS.items():
        if type(model) is kind.model_class:
            return name
    return None
