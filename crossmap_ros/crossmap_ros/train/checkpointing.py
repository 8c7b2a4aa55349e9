"""RNG states for exact resume (train/driver.py writes last/) and exported policies, in
model/checkpoint.py's safetensors + JSON format.

`<out>/best/` (nav), `cmt/` (DBT), `speaker/`: a plain model checkpoint (what the navigator and
`crossmap eval --checkpoint` load through model/policy_loader.load_policy) whose
trainer_state.json says how it was trained (ablation, max_steps: its inference contract).
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path
from typing import Any

import torch
from torch import nn

from crossmap_ros.model.checkpoint import save_checkpoint
from crossmap_ros.model.lexicon import write_lexicon
from crossmap_ros.outputs import atomic_dir


def rng_state(generator: torch.Generator) -> dict[str, list[int]]:
    """Torch's global RNG (dropout) and the sampling/masking generator, as JSON-able byte lists."""
    state = {"torch": torch.get_rng_state().tolist(), "generator": generator.get_state().tolist()}
    if torch.cuda.is_available():
        state["cuda"] = torch.cuda.get_rng_state().tolist()
    return state


def set_rng_state(state: dict[str, list[int]], generator: torch.Generator) -> None:
    torch.set_rng_state(torch.tensor(state["torch"], dtype=torch.uint8))
    generator.set_state(torch.tensor(state["generator"], dtype=torch.uint8))
    if "cuda" in state and torch.cuda.is_available():
        torch.cuda.set_rng_state(torch.tensor(state["cuda"], dtype=torch.uint8))


def save_policy(directory: Path, model: nn.Module, train_info: dict[str, Any],
                training_texts: Iterable[str] | None = None, texts_source: str = "") -> None:
    """The deployable checkpoint, with how it was trained (ablation, max_steps, metrics) and, given
    the training instructions, their lexicon (model/lexicon.py: what the robot reads misheard words as)."""
    with atomic_dir(directory) as tmp:
        save_checkpoint(tmp, model, trainer_state=train_info)
        if training_texts is not None:
            write_lexicon(tmp, training_texts, texts_source)
