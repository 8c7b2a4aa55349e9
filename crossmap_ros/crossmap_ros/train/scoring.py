"""A navigator scored on many episode lists with one world load and one model load.

Why: the robustness copies, the speaker-written instructions and the fixed stale-check subset are
episode lists that are not (all) splits on disk; each is scored with the reference metrics exactly
as `crossmap eval --checkpoint` scores a split (greedy rollouts, the checkpoint's ablation and
step limit).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch

from crossmap_ros.eval.nav_metrics import evaluate_trajectories
from crossmap_ros.eval.trajectories import parse_submission
from crossmap_ros.model.language import InstructionTokenizer
from crossmap_ros.model.policy_loader import load_policy
from crossmap_ros.model.precision import autocast, resolve_precision
from crossmap_ros.train.data import InstructionDataset
from crossmap_ros.train.env import NavEnv, WorldTables
from crossmap_ros.train.evaluate import policy_trajectories
from crossmap_ros.world.r2r import Episode


class NavigatorScorer:
    """One checkpoint on one world (anything with .graphs and .features), its rollouts in
    `precision` resolved as the navigator resolves it (`self.precision` says what ran)."""

    def __init__(self, world: Any, checkpoint: str | Path, device: str = "cpu", batch_size: int = 64,
                 precision: str = "auto") -> None:
        self.world, self.device, self.batch_size = world, torch.device(device), batch_size
        self.precision = resolve_precision(precision, self.device)
        policy = load_policy(checkpoint, self.device)
        self.model, self.contract = policy.model, policy.contract
        self.env = NavEnv(WorldTables.build(world), self.contract.max_steps, blind=self.contract.blind)
        self.tokenizer = InstructionTokenizer(self.contract.max_tokens)

    def trajectories(self, episodes: Sequence[Episode], rows: np.ndarray | None = None) -> list[dict]:
        """R2R-format greedy trajectories of every instruction (or of instruction `rows`)."""
        data = InstructionDataset.build(episodes, self.tokenizer, self.contract.ablation)
        with autocast(self.precision.used, self.device):
            return policy_trajectories(self.model, self.env, data, self.device, self.batch_size, rows)

    def score(self, episodes: Sequence[Episode], rows: np.ndarray | None = None) -> dict[str, float]:
        """Aggregate reference metrics (SR, SPL, NE, nDTW, ...) of the rollouts."""
        summary, _ = evaluate_trajectories(self.world.graphs, list(episodes),
                                           parse_submission(self.trajectories(episodes, rows)))
        return summary
