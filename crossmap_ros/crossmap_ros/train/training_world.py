"""The setup every training phase and the evaluation share: world, tables, tokenizer, datasets.

One chain in one place, so the nav trainer, DBT, the speaker run and `crossmap eval` read a
world, precompute its tables and tokenise its splits identically.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from crossmap_ros.model.config import MAX_TOKENS
from crossmap_ros.model.language import InstructionTokenizer
from crossmap_ros.model.lexicon import Lexicon, read_episodes
from crossmap_ros.train.data import InstructionDataset
from crossmap_ros.train.env import WorldTables
from crossmap_ros.world.world import World


@dataclass(frozen=True)
class TrainingWorld:
    """A loaded world, its navigation tables, one tokenizer and its tokenised splits by name."""

    directory: Path
    world: World
    tables: WorldTables
    tokenizer: InstructionTokenizer
    data: dict[str, InstructionDataset]

    @classmethod
    def load(cls, world_dir: Path, splits: Sequence[str], ablation: str = "none",
             max_tokens: int = MAX_TOKENS, optional_splits: Sequence[str] = (),
             lexicon: Lexicon | None = None) -> TrainingWorld:
        """Load `world_dir` and tokenise `splits` (KeyError naming the world's splits when one is
        missing) and those of `optional_splits` the world has, under `ablation`, `max_tokens` wide;
        with a checkpoint's `lexicon`, the instructions read as the robot reads them."""
        world = World.load(world_dir)
        tokenizer = InstructionTokenizer(max_tokens)
        names = [*splits, *(s for s in optional_splits if s in world.splits)]
        data = {s: InstructionDataset.build(read_episodes(lexicon, world.split(s)), tokenizer, ablation)
                for s in names}
        return cls(Path(world_dir), world, WorldTables.build(world), tokenizer, data)
