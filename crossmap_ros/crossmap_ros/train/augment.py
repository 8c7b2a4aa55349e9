"""Language augmentation in training: instructions rewritten on the fly as people might say them.

With probability `prob` a training instruction of a batch is replaced by a random rewrite from
world/spoken.py with the AUGMENT vocabulary (synonyms for some room names, verbs and stop words,
a polite wrapper, speech-recogniser lower case without punctuation). The robustness evaluation
uses the HELD_OUT vocabulary, which shares no replacement word with AUGMENT, so a model trained
with augmentation is still scored on words it never saw. The rewrite of row r at update u
depends only on (seed, u, r): resumed and multi-process runs draw the same words.

Wiring (trainer): build the train split as
    data = augment_dataset(InstructionDataset.build(...), tokenizer, config.language_augment, config.seed, ablation)
and take `for_update(data, update)` as the batch's dataset each update.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch

from crossmap_ros.model.language import InstructionTokenizer
from crossmap_ros.train.data import InstructionDataset
from crossmap_ros.world.spoken import AUGMENT, Vocabulary, asr, polite, synonyms

SYNONYM_P, SYNONYM_RATE, POLITE_P, ASR_P = 0.7, 0.5, 0.35, 0.4
"""Per rewritten instruction: chance of synonyms (each template word swapped with SYNONYM_RATE),
of a polite wrapper and of speech-recogniser output; at least one applies."""


def augment_text(text: str, rng: np.random.Generator, vocabulary: Vocabulary = AUGMENT) -> str:
    """A random spoken-style rewrite of one instruction (never the text unchanged by choice)."""
    kinds = rng.random(3) < (SYNONYM_P, POLITE_P, ASR_P)
    if not kinds.any():
        kinds[int(rng.integers(3))] = True
    if kinds[0]:
        text = synonyms(text, vocabulary, rng, rate=SYNONYM_RATE)
    if kinds[1]:
        text = polite(text, vocabulary, rng)
    if kinds[2]:
        text = asr(text)
    return text


def lexicon_texts(texts: Sequence[str], prob: float, seed: int = 0) -> list[str]:
    """The instructions a model trained with augmentation `prob` learnt words from: `texts`, and
    with prob > 0 one rewrite of each (its lexicon must hold the augmentation words too, or the
    robot would read words the model knows as unknown)."""
    if prob <= 0.0:
        return list(texts)
    return [*texts, *(augment_text(text, np.random.default_rng([seed, i])) for i, text in enumerate(texts))]


@dataclass
class AugmentedDataset(InstructionDataset):
    """An InstructionDataset whose `text()` rewrites a `prob` share of the rows (see module doc)."""

    tokenizer: InstructionTokenizer | None = None
    prob: float = 0.0
    seed: int = 0
    update: int = 0

    def at(self, update: int) -> AugmentedDataset:
        """The dataset as update `update` sees it (arrays shared, not copied)."""
        return dataclasses.replace(self, update=update)

    def text(self, rows: Sequence[int], device: torch.device) -> tuple[torch.Tensor, torch.Tensor]:
        rows = np.asarray(rows)
        ids, mask = self.input_ids[rows].copy(), self.attention_mask[rows].copy()
        chosen, texts = [], []
        for i, row in enumerate(rows):
            rng = np.random.default_rng([self.seed, self.update, int(row)])
            if rng.random() < self.prob:
                chosen.append(i)
                texts.append(augment_text(self.items[row].instruction, rng))
        if chosen:
            assert self.tokenizer is not None
            encoded = self.tokenizer.encode(texts)
            ids[chosen] = encoded.input_ids.numpy()
            mask[chosen] = encoded.attention_mask.numpy()
        return torch.from_numpy(ids).to(device), torch.from_numpy(mask).to(device)


def augment_dataset(data: InstructionDataset, tokenizer: InstructionTokenizer, prob: float,
                    seed: int = 0, ablation: str = "none") -> InstructionDataset:
    """`data` itself when `prob` is 0 or the instruction is blanked (no_language), else its augmenting view."""
    if not 0.0 <= prob <= 1.0:
        raise ValueError(f"language augmentation probability must lie in [0, 1], got {prob}")
    if prob == 0.0 or ablation == "no_language":
        return data
    return AugmentedDataset(data.items, data.input_ids, data.attention_mask, tokenizer, prob, seed)


def for_update(data: InstructionDataset, update: int) -> InstructionDataset:
    """The dataset a training update reads: the augmenting view at `update`, or `data` itself."""
    return data.at(update) if isinstance(data, AugmentedDataset) else data
