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
from crossmap_ros.model.inference import CandidateEdge, NavigationPolicy
from crossmap_ros.model.language import InstructionTokenizer
from crossmap_ros.model.lexicon import read_episodes
from crossmap_ros.model.policy_loader import load_policy
from crossmap_ros.model.precision import autocast, resolve_precision
from crossmap_ros.train.data import InstructionDataset, InstructionItem
from crossmap_ros.train.env import NavEnv, WorldTables
from crossmap_ros.eval.rollouts.agents import policy_trajectories
from crossmap_ros.world.r2r import Episode


class NavigatorScorer:
    """One checkpoint on one world (anything with .graphs and .features), its rollouts in
    `precision` resolved as the navigator resolves it (`self.precision` says what ran)."""

    def __init__(self, world: Any, checkpoint: str | Path, device: str = "cpu", batch_size: int = 64,
                 precision: str = "auto") -> None:
        self.world, self.device, self.batch_size = world, torch.device(device), batch_size
        self.precision = resolve_precision(precision, self.device)
        policy = load_policy(checkpoint, self.device)
        self.model, self.contract, self.lexicon = policy.model, policy.contract, policy.lexicon
        self.env = NavEnv(WorldTables.build(world), self.contract.max_steps, blind=self.contract.blind)
        self.tokenizer = InstructionTokenizer(self.contract.max_tokens)

    def trajectories(self, episodes: Sequence[Episode], rows: np.ndarray | None = None) -> list[dict]:
        """R2R-format greedy trajectories of every instruction (or of instruction `rows`)."""
        data = InstructionDataset.build(read_episodes(self.lexicon, episodes), self.tokenizer, self.contract.ablation)
        with autocast(self.precision.used, self.device):
            return policy_trajectories(self.model, self.env, data, self.device, self.batch_size, rows)

    def score(self, episodes: Sequence[Episode], rows: np.ndarray | None = None) -> dict[str, float]:
        """Aggregate reference metrics (SR, SPL, NE, nDTW, ...) of the rollouts."""
        summary, _ = evaluate_trajectories(self.world.graphs, list(episodes),
                                           parse_submission(self.trajectories(episodes, rows)))
        return summary


def robot_path(policy: NavigationPolicy, tables: WorldTables, item: InstructionItem) -> list[str]:
    """The viewpoints the robot's own policy visits following `item` (its panorama and edges at
    every node it reaches, as the map server serves them): what the navigator node runs."""
    ep = item.episode
    node, heading, path = tables.index[(ep.scan, ep.path[0])], float(ep.heading), [ep.path[0]]
    policy.reset(item.instruction)
    while True:
        slots = np.flatnonzero(tables.cand_mask[node])
        edges = [CandidateEdge(tables.keys[tables.cand_target[node, s]][1], float(tables.cand_heading[node, s]),
                               float(tables.cand_elevation[node, s]), float(tables.cand_distance[node, s]))
                 for s in slots]
        decision = policy.step(tables.panoramas(np.array([node]))[0], heading, edges)
        if decision.stop:
            return path
        node, heading = int(tables.cand_target[node, slots[decision.index - 1]]), decision.heading
        path.append(decision.target_id)


def robot_score(policy: NavigationPolicy, world: Any, episodes: Sequence[Episode],
                rows: Sequence[int]) -> dict[str, float]:
    """Reference metrics of the robot's policy (batch 1, its own runtime) on instruction `rows`."""
    tables = WorldTables.build(world)
    every = InstructionDataset.build(episodes, policy.tokenizer).items
    items = [every[r] for r in rows]
    submission = [{"instr_id": item.instr_id, "trajectory": [[vp, 0.0, 0.0] for vp in robot_path(policy, tables, item)]}
                  for item in items]
    summary, _ = evaluate_trajectories(world.graphs, list(episodes), parse_submission(submission))
    return summary
