"""What every training phase's config shares: one optimizer block and one strict JSON round-trip.

The nav (train/config.TrainConfig), DBT (train/dbt/config.DBTConfig) and speaker
(train/speaker/config.SpeakerRunConfig) configs subclass `RunConfig`, so the optimizer defaults,
the betas choice, the learning-rate schedule and run.json's reading are written once. Torch-free
at import (the CLI parsers import the configs).

The schedule is a pure function of the update number (`lr_at`), not a torch scheduler: a loop sets
it before every optimizer step (`set_lr`), so an exact resume needs no scheduler state, only the
update counter every checkpoint already has.
"""

from __future__ import annotations

import dataclasses
import math
import typing
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, ClassVar, TypeVar

if TYPE_CHECKING:
    import torch
    from torch import nn

Config = TypeVar("Config", bound="RunConfig")

OPTIMIZERS = ("adam", "adamw")
LR_DECAYS = ("none", "linear", "cosine")


@dataclass
class RunConfig:
    """Optimizer settings (Adam or AdamW, lr schedule, clipping) and the run.json round-trip."""

    lr: float = 5e-4
    """Peak learning rate: the constant rate without a schedule, the rate after warm-up with one."""
    betas: tuple[float, float] = (0.9, 0.999)
    """Adam's usual betas. Table 1 prints (0.99, 0.9), which breaks Adam's condition
    beta1 < sqrt(beta2); measured on the embedded world (CMT small, 570 pre-training updates,
    docs/RESULTS.md) it halves val_unseen SR (0.205 against 0.39), so only the nav `paper` preset
    keeps it as printed."""
    weight_decay: float = 0.0
    """adam: L2 penalty added to every trainable parameter's gradient (torch.optim.Adam's);
    adamw: decoupled decay of the weight matrices only (`decay_groups`)."""
    grad_clip: float = 5.0
    """Maximum gradient norm per update (0: no clipping)."""
    optimizer: str = field(default="adam", metadata={"choices": OPTIMIZERS})
    """`adam` (every parameter alike, as before the field existed) or `adamw` (decoupled weight
    decay on weight matrices, none on biases, norms, embeddings and other 1-d parameters: HAMT's
    and DUET's recipe for transformers trained from scratch)."""
    warmup_updates: int = 0
    """Updates of linear warm-up from 0 to `lr` (0: none)."""
    lr_decay: str = field(default="none", metadata={"choices": LR_DECAYS})
    """After warm-up: `none` (constant lr), `linear` or `cosine` decay to lr_min_ratio * lr at the
    phase's last update."""
    lr_min_ratio: float = 0.0
    """The decayed lr at the end, as a share of `lr`."""

    BEFORE_FIELD: ClassVar[dict[str, Any]] = {}
    """For fields whose default changed a phase's recipe: the value a run.json written before the
    field existed stands for, so `--resume` keeps the recipe that run started with."""

    def __post_init__(self) -> None:
        self.check_optimizer()

    def check_optimizer(self) -> None:
        """ValueError naming the first field of the optimizer block that no run could use."""
        name = type(self).__name__
        if self.optimizer not in OPTIMIZERS:
            raise ValueError(f"{name}: optimizer must be one of {OPTIMIZERS}, got {self.optimizer!r}")
        if self.lr_decay not in LR_DECAYS:
            raise ValueError(f"{name}: lr_decay must be one of {LR_DECAYS}, got {self.lr_decay!r}")
        if not isinstance(self.warmup_updates, int) or isinstance(self.warmup_updates, bool) or self.warmup_updates < 0:
            raise ValueError(f"{name}: warmup_updates must be an integer >= 0, got {self.warmup_updates!r}")
        if not 0.0 <= self.lr_min_ratio <= 1.0:
            raise ValueError(f"{name}: lr_min_ratio must lie in [0, 1], got {self.lr_min_ratio!r}")
        if not self.lr > 0.0:
            raise ValueError(f"{name}: lr must be > 0, got {self.lr!r}")
        if self.weight_decay < 0.0:
            raise ValueError(f"{name}: weight_decay must be >= 0, got {self.weight_decay!r}")
        if self.lr_decay == "none" and self.lr_min_ratio != 0.0:
            raise ValueError(f"{name}: lr_min_ratio={self.lr_min_ratio!r} does nothing without lr_decay "
                             "(linear or cosine)")
        if self.optimizer == "adamw" and self.weight_decay == 0.0:
            raise ValueError(f"{name}: optimizer='adamw' with weight_decay=0 is Adam; set weight_decay "
                             "(0.01 in HAMT and DUET) or use optimizer='adam'")

    # ----- learning-rate schedule ---------------------------------------------------------
    def lr_at(self, update: int, updates: int) -> float:
        """The lr of the optimizer step that follows `update` completed updates (0-based) of a
        phase of `updates` in all.

        Warm-up: lr * (update + 1) / warmup_updates for the first warmup_updates steps, so the
        first step already moves and the last warm-up step runs at lr. Then, with progress
        p = (update - warmup_updates) / (updates - warmup_updates), clipped to [0, 1]: linear
        lr * (1 - (1 - r) p), cosine lr * (r + (1 - r) (1 + cos(pi p)) / 2), r = lr_min_ratio, so
        the lr reaches r * lr at `updates` (and stays there past it). Without a schedule: `lr`.
        A resume that changes `updates` puts the rest of the run on the new curve: the lr jumps
        to that curve's value (up, when a decayed run is extended).
        """
        if update < 0 or updates <= 0:
            raise ValueError(f"lr_at: need update >= 0 and updates > 0, got update={update}, updates={updates}")
        if update < self.warmup_updates:
            return self.lr * (update + 1) / self.warmup_updates
        if self.lr_decay == "none":
            return self.lr
        progress = min(1.0, (update - self.warmup_updates) / max(1, updates - self.warmup_updates))
        r = self.lr_min_ratio
        if self.lr_decay == "linear":
            return self.lr * (1.0 - (1.0 - r) * progress)
        return self.lr * (r + (1.0 - r) * 0.5 * (1.0 + math.cos(math.pi * progress)))

    def set_lr(self, optimizer: torch.optim.Optimizer, update: int, updates: int) -> float:
        """Set every param group's lr to `lr_at(update, updates)` (call before each optimizer
        step); returns it, for the log."""
        lr = self.lr_at(update, updates)
        for group in optimizer.param_groups:
            group["lr"] = lr
        return lr

    # ----- optimizer ------------------------------------------------------------------------
    def make_optimizer(self, model: nn.Module) -> torch.optim.Optimizer:
        """The block's optimizer over the model's trainable parameters: Adam, or AdamW with the
        parameter groups of `decay_groups`."""
        import torch

        if self.optimizer == "adamw":
            return torch.optim.AdamW(decay_groups(model, self.weight_decay), lr=self.lr, betas=self.betas,
                                     weight_decay=self.weight_decay)
        params = [p for p in model.parameters() if p.requires_grad]
        return torch.optim.Adam(params, lr=self.lr, betas=self.betas, weight_decay=self.weight_decay)

    def apply_adam_settings(self, optimizer: torch.optim.Optimizer) -> None:
        """Set lr, betas and weight decay of every param group from this block. A restored
        optimizer state carries the param_groups it was saved with, so without this a resumed
        run's `--lr` would be recorded in run.json and silently not used. A group marked
        `"decay": False` (AdamW's no-decay group) keeps weight decay 0. The lr set here is the
        peak; a scheduled loop's `set_lr` before the next step replaces it with the update's."""
        for group in optimizer.param_groups:
            decay = self.weight_decay if group.get("decay", True) else 0.0
            group.update(lr=self.lr, betas=tuple(self.betas), weight_decay=decay)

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


def decay_groups(model: nn.Module, weight_decay: float) -> list[dict[str, Any]]:
    """AdamW's two param groups over the model's trainable parameters: {"decay": True,
    "weight_decay": weight_decay} for the weight matrices (Linear, attention, conv, LSTM: every
    parameter of 2 or more dimensions outside an embedding), {"decay": False, "weight_decay": 0}
    for the rest: biases, LayerNorm and other norm weights, nn.Embedding tables (words,
    positions), and learned vectors such as the CMT's [STOP] and [MASK]. Decaying those pulls
    norms' gains and embeddings toward 0, which regularises nothing useful. The "decay" key
    survives an optimizer state's save and load, so `apply_adam_settings` keeps the split."""
    from torch import nn

    norms = (nn.LayerNorm, nn.GroupNorm, nn.RMSNorm, nn.modules.batchnorm._NormBase)
    decay: list[nn.Parameter] = []
    keep: list[nn.Parameter] = []
    seen: set[int] = set()
    for module in model.modules():
        for param in module.parameters(recurse=False):
            if not param.requires_grad or id(param) in seen:
                continue
            seen.add(id(param))
            plain = param.dim() >= 2 and not isinstance(module, (nn.Embedding, *norms))
            (decay if plain else keep).append(param)
    return [{"params": decay, "weight_decay": weight_decay, "decay": True},
            {"params": keep, "weight_decay": 0.0, "decay": False}]
