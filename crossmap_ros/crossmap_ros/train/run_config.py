"""What every training phase's config shares: one Adam block and one strict JSON round-trip.

The nav (train/config.TrainConfig), DBT (train/dbt/config.DBTConfig) and speaker
(train/speaker/config.SpeakerRunConfig) configs subclass `RunConfig`, so the optimizer defaults,
the betas choice and run.json's reading are written once. Torch-free at import (the CLI parsers
import the configs).
"""

from __future__ import annotations

import dataclasses
import typing
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar, TypeVar

if TYPE_CHECKING:
    import torch
    from torch import nn

Config = TypeVar("Config", bound="RunConfig")


@dataclass
class RunConfig:
    """Adam settings (every phase trains with Adam) and the run.json round-trip."""

    lr: float = 5e-4
    """Adam's learning rate."""
    betas: tuple[float, float] = (0.9, 0.999)
    """Adam's usual betas. Table 1 prints (0.99, 0.9), which breaks Adam's condition
    beta1 < sqrt(beta2); measured on the embedded world (CMT small, 570 pre-training updates,
    docs/RESULTS.md) it halves val_unseen SR (0.205 against 0.39), so only the nav `paper` preset
    keeps it as printed."""
    weight_decay: float = 0.0
    """Adam's (L2) weight decay."""
    grad_clip: float = 5.0
    """Maximum gradient norm per update (0: no clipping)."""

    BEFORE_FIELD: ClassVar[dict[str, Any]] = {}
    """For fields whose default changed a phase's recipe: the value a run.json written before the
    field existed stands for, so `--resume` keeps the recipe that run started with."""

    def adam(self, model: nn.Module) -> torch.optim.Adam:
        """Adam over the model's trainable parameters, with this block's settings."""
        import torch

        params = [p for p in model.parameters() if p.requires_grad]
        return torch.optim.Adam(params, lr=self.lr, betas=self.betas, weight_decay=self.weight_decay)

    def apply_adam_settings(self, optimizer: torch.optim.Optimizer) -> None:
        """Set lr, betas and weight decay of every param group from this block. A restored Adam
        state carries the param_groups it was saved with, so without this a resumed run's `--lr`
        would be recorded in run.json and silently not used."""
        for group in optimizer.param_groups:
            group.update(lr=self.lr, betas=tuple(self.betas), weight_decay=self.weight_decay)

    def clip_gradients(self, model: nn.Module) -> None:
        """Scale the model's gradients to norm grad_clip at most (no-op when grad_clip is 0)."""
        if self.grad_clip > 0:
            from torch.nn.utils import clip_grad_norm_

            clip_grad_norm_(model.parameters(), self.grad_clip)

    def to_dict(self) -> dict[str, Any]:
        """JSON-able fields (run.json); `from_dict` reads them back."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls: type[Config], data: dict[str, Any]) -> Config:
        """The config of a run.json entry: unknown keys refused by name, JSON lists back to tuples.

        Keys a run.json written before a field existed lacks take `BEFORE_FIELD`'s value, else
        the field's default.
        """
        names = [f.name for f in dataclasses.fields(cls)]
        unknown = sorted(set(data) - set(names))
        if unknown:
            raise ValueError(f"{cls.__name__}: unknown key(s) {', '.join(map(repr, unknown))} "
                             f"(known: {', '.join(names)})")
        hints = typing.get_type_hints(cls)
        data = {**cls.BEFORE_FIELD, **data}
        restored = {k: tuple(v) if typing.get_origin(hints[k]) is tuple else v for k, v in data.items()}
        return cls(**restored)
