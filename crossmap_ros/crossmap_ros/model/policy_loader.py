"""The one way to load a navigation checkpoint: the model together with its inference contract.

The navigator node (through NavigationPolicy), `crossmap eval`, the scorers, the trainer's final
evaluation and the path describer all load navigators here, so they all run a checkpoint under the
ablation, step limit and tokenizer width it was trained with (model/contract.py).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch

from .checkpoint import CheckpointError, load_model, load_trainer_state, read_config
from .contract import InferenceContract
from .interface import NavigationModel
from .language import TOKENIZER_NAME
from .lexicon import Lexicon, load_lexicon
from .registry import MODEL_KINDS


@dataclass(frozen=True)
class LoadedPolicy:
    model: NavigationModel
    """In eval mode, on the requested device."""
    contract: InferenceContract
    train_info: dict[str, Any]
    """trainer_state.json as training wrote it (update, metrics, ...); {} when there is none."""
    lexicon: Lexicon | None = None
    """The training instructions' words (lexicon.json, model/lexicon.py); None for checkpoints without one."""


def load_policy(directory: str | Path, device: str | torch.device = "cpu") -> LoadedPolicy:
    """Load a navigator checkpoint; CheckpointError for another kind of model, a tokenizer this
    package does not have, or training info the model cannot run under (checked before the weights
    are read)."""
    directory = Path(directory)
    kind, config, meta = read_config(directory)
    if not MODEL_KINDS[kind].navigates:
        raise CheckpointError(f"{directory}: a {kind} checkpoint is not a navigation policy")
    tokenizer = meta.get("tokenizer", TOKENIZER_NAME)
    if tokenizer != TOKENIZER_NAME:
        raise CheckpointError(f"{directory}: trained with tokenizer {tokenizer!r}, this package has {TOKENIZER_NAME!r}")
    train_info = load_trainer_state(directory) or {}
    try:
        contract = InferenceContract.of(config, train_info)
    except ValueError as err:
        raise CheckpointError(f"{directory / 'trainer_state.json'}: {err}") from None
    try:
        lexicon = load_lexicon(directory)
    except ValueError as err:
        raise CheckpointError(str(err)) from None
    return LoadedPolicy(load_model(directory, device), contract, train_info, lexicon)
