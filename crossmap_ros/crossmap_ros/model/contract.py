"""InferenceContract: the inputs a navigation checkpoint was trained on, for everyone who runs it.

The robot (model/inference.NavigationPolicy), `crossmap eval` and the scorers read it from the
checkpoint through model/policy_loader.load_policy, so one checkpoint never runs under different
inputs on the robot and in evaluation. Torch-free, so train/config.py can share ABLATIONS.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from .config import MAX_TOKENS

ABLATIONS = ("none", "no_language", "no_vision")
"""no_language: instruction blanked to CLS + SEP; no_vision: view and candidate features zeroed."""
MAX_STEPS = 15
"""The one step-limit default (actions incl. STOP): every training config's `max_steps`, the
navigator's `max_steps` parameter, and the limit of a checkpoint whose training info gives none."""


@dataclass(frozen=True)
class InferenceContract:
    ablation: str = "none"
    max_steps: int = MAX_STEPS
    """Model calls per episode; after that many the episode ends (NavEnv) / STOP is forced (robot)."""
    max_tokens: int = MAX_TOKENS
    """Tokenizer width: [CLS] + max_tokens - 2 subwords + [SEP]."""

    @property
    def blank_language(self) -> bool:
        return self.ablation == "no_language"

    @property
    def blind(self) -> bool:
        return self.ablation == "no_vision"

    @classmethod
    def of(cls, config: Any, train_info: dict[str, Any]) -> InferenceContract:
        """The contract of a model `config` and the checkpoint's trainer_state.json (train/
        checkpointing.save_policy writes ablation and max_steps).

        Defaults, for checkpoints without them (resume folders, models saved outside a training
        run): no ablation (every phase that ablates records it), and MAX_STEPS capped at the model's
        max_actions (its KV cache holds no more steps). ValueError for an unknown ablation or a
        step limit the model cannot run.
        """
        ablation = train_info.get("ablation", "none")
        if ablation not in ABLATIONS:
            raise ValueError(f"unknown ablation {ablation!r}; known: {list(ABLATIONS)}")
        max_steps = train_info.get("max_steps", min(MAX_STEPS, config.max_actions))
        if not isinstance(max_steps, int) or not 0 < max_steps <= config.max_actions:
            raise ValueError(f"max_steps {max_steps!r} must be an integer in [1, max_actions="
                             f"{config.max_actions}]")
        return cls(ablation, max_steps, config.max_tokens)
