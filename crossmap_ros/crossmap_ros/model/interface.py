"""NavigationModel: what the trainer, the rollouts and the robot's NavigationPolicy call on a navigator.

The CMT and the Seq2Seq baseline satisfy it (model/cmt.py's docstring gives the shapes); a model
kind registered with `navigates=True` (model/registry.py) must too, which
test_model_registry checks with `isinstance` (runtime_checkable: members are present).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

if TYPE_CHECKING:
    import torch

    from .cmt import NavBatch, NavOutput


@runtime_checkable
class NavigationModel(Protocol):
    config: Any
    """The model's config (view_dim, max_actions, max_tokens, ...)."""
    supports_path_masking: bool
    """Whether `forward(batch, mask_actions)` and `sample_path_mask` exist: pre-training adds the
    cross-modal path-masking loss only for such models."""
    view_norm: Any
    """layers.FeatureNorm of the view features when config.normalize_features, else None
    (train/config.build_model sets its statistics)."""

    def encode_text(self, input_ids: torch.Tensor, attention_mask: torch.Tensor) -> Any:
        """The instruction memory that `step` reads (selectable by episode: `.select(index)`)."""

    def step(self, text: Any, views: torch.Tensor, view_angles: torch.Tensor, cand_feats: torch.Tensor,
             cand_angles: torch.Tensor, cand_mask: torch.Tensor, action_input: torch.Tensor,
             cache: Any = None) -> tuple[torch.Tensor, torch.Tensor, Any]:
        """One step for B episodes: (logits (B, 1+C), state (B, D), cache for the next step)."""

    def forward(self, batch: NavBatch, mask_actions: torch.Tensor | None = None) -> NavOutput:
        """Teacher-forced logits of every step of a batch."""
