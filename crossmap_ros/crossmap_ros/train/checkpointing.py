"""Resumable training state and exported policies, in model/checkpoint.py's safetensors + JSON format.

`<out>/last/`: model + optimizer (rank 0) and trainer_state.json (counters and rank 0's RNG
states); every other rank r writes its RNG states to `rng_rank<r>.json`, so a resumed run
continues exactly where it stopped. `<out>/best/`: a plain model checkpoint (what the navigator
and `crossmap eval --checkpoint` load through model/policy_loader.load_policy) whose
trainer_state.json says how it was trained (ablation, max_steps: its inference contract).
"""

from __future__ import annotations

import json
import shutil
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import torch
from torch import nn

from crossmap_ros.model.checkpoint import (
    load_weights,
    load_optimizer_state,
    load_trainer_state,
    read_json,
    save_checkpoint,
)
from crossmap_ros.model.lexicon import write_lexicon
from crossmap_ros.outputs import atomic_dir

STATE_FILE = "trainer_state.json"
"""The file of a resumable state folder that holds its counters and RNG states (model/checkpoint.py)."""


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


def save_state(directory: Path, model: nn.Module, optimizer: torch.optim.Optimizer,
               counters: dict[str, Any], generator: torch.Generator, rank: int) -> None:
    """Rank r > 0 writes its RNG file first (rank 0 renames the folder after a barrier)."""
    if rank == 0:
        with atomic_dir(directory) as tmp:
            save_checkpoint(tmp, model, optimizer, {"counters": counters, "rng": rng_state(generator)})
            for extra in directory.glob("rng_rank*.json"):
                shutil.copy(extra, tmp / extra.name)
    else:
        directory.mkdir(parents=True, exist_ok=True)
        (directory / f"rng_rank{rank}.json").write_text(json.dumps(rng_state(generator)))


def load_state(directory: Path, model: nn.Module, optimizer: torch.optim.Optimizer,
               generator: torch.Generator, rank: int, device: torch.device) -> dict[str, Any]:
    """Restore weights, optimizer and this rank's RNGs; returns the counters."""
    state = load_trainer_state(directory)
    load_weights(directory, model)
    load_optimizer_state(directory, optimizer, device)
    if rank == 0:
        rng = state["rng"]
    else:
        path = directory / f"rng_rank{rank}.json"
        if not path.is_file():
            raise FileNotFoundError(f"{path}: resume with as many processes as the run was started with")
        rng = read_json(path)
    set_rng_state(rng, generator)
    return state["counters"]


def save_policy(directory: Path, model: nn.Module, train_info: dict[str, Any],
                training_texts: Iterable[str] | None = None, texts_source: str = "") -> None:
    """The deployable checkpoint, with how it was trained (ablation, max_steps, metrics) and, given
    the training instructions, their lexicon (model/lexicon.py: what the robot reads misheard words as)."""
    with atomic_dir(directory) as tmp:
        save_checkpoint(tmp, model, trainer_state=train_info)
        if training_texts is not None:
            write_lexicon(tmp, training_texts, texts_source)
