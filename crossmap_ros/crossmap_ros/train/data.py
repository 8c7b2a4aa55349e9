"""Instruction-level training data: tokenised once, collated into model.NavBatch tensors.

One item per instruction (instr_id "<path_id>_<k>", as the R2R evaluators expect). The whole
split is tokenised in one call when the dataset is built, so a batch is only array indexing.
Teacher-forced batches walk the reference path; their targets are the shortest-path teacher
actions from each visited node (equal to the reference move on shortest-path episodes).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch

from crossmap_ros.model.cmt import NavBatch
from crossmap_ros.model.language import InstructionTokenizer, blank_instructions
from crossmap_ros.train.config import ABLATIONS
from crossmap_ros.train.env import STOP, EpisodeStart, Observation, WorldTables
from crossmap_ros.world.geometry import EDGE_ANGLE_DIM, NUM_VIEWS, VIEW_ANGLE_DIM
from crossmap_ros.world.r2r import Episode, InstructionItem, expand_instructions

IGNORE = -100
"""Target value of padded steps (torch cross_entropy's default ignore_index)."""


@dataclass
class InstructionDataset:
    """Instruction items of one split with their token ids, built once (tokenisation cached)."""

    items: list[InstructionItem]
    input_ids: np.ndarray
    """(N, L) int64"""
    attention_mask: np.ndarray
    """(N, L) bool"""

    @classmethod
    def build(
        cls, episodes: Sequence[Episode], tokenizer: InstructionTokenizer, ablation: str = "none"
    ) -> InstructionDataset:
        """Tokenise every instruction; `no_language` keeps only CLS and SEP (instruction blanked)."""
        if ablation not in ABLATIONS:
            raise ValueError(f"unknown ablation {ablation!r}; choose from {ABLATIONS}")
        items = expand_instructions(episodes)
        if not items:
            raise ValueError("no instructions in this split")
        encoded = tokenizer.encode([item.instruction for item in items])
        if ablation == "no_language":
            encoded = blank_instructions(encoded, tokenizer)
        return cls(items, encoded.input_ids.numpy(), encoded.attention_mask.numpy())

    def __len__(self) -> int:
        return len(self.items)

    def starts(self, rows: Sequence[int]) -> list[EpisodeStart]:
        """Env start states (start node, heading, goal) of the chosen items."""
        out = []
        for r in rows:
            item = self.items[r]
            ep = item.episode
            out.append(EpisodeStart(item.instr_id, ep.scan, ep.path[0], float(ep.heading), ep.path[-1]))
        return out

    def text(self, rows: Sequence[int], device: torch.device) -> tuple[torch.Tensor, torch.Tensor]:
        rows = np.asarray(rows)
        return (
            torch.from_numpy(self.input_ids[rows]).to(device),
            torch.from_numpy(self.attention_mask[rows]).to(device),
        )


def epoch_batches(n_items: int, global_batch: int, update: int, seed: int) -> np.ndarray:
    """Item rows of the global batch of `update`: the stream's rows update * global_batch onward.

    Stateless, so a resumed run draws exactly the batches the uninterrupted run would have.
    """
    return stream_rows(n_items, update * global_batch, global_batch, seed)


def stream_rows(n_items: int, start: int, count: int, seed: int) -> np.ndarray:
    """Rows start .. start + count - 1 of one stream: seeded permutations (epochs) laid end to end.

    A caller whose batches change size (DBT's human share) keeps a cursor of rows consumed and
    draws from it, so no row repeats before every row has been drawn once.
    """
    rows = np.empty(count, dtype=np.int64)
    filled = 0
    while filled < count:
        epoch, offset = divmod(start + filled, n_items)
        perm = np.random.default_rng([seed, epoch]).permutation(n_items)
        take = min(count - filled, n_items - offset)
        rows[filled : filled + take] = perm[offset : offset + take]
        filled += take
    return rows


@dataclass
class StepRecord:
    """Numpy (B, T, ...) step tensors of B episodes, from teacher forcing or from a rollout."""

    views: np.ndarray
    view_angles: np.ndarray
    cand_feats: np.ndarray
    cand_angles: np.ndarray
    cand_mask: np.ndarray
    action_inputs: np.ndarray
    step_mask: np.ndarray
    targets: np.ndarray
    """(B, T) int64 teacher action, IGNORE where padded."""

    @classmethod
    def empty(cls, batch: int, steps: int, tables: WorldTables) -> StepRecord:
        f, c = tables.feature_dim, tables.max_candidates
        return cls(
            views=np.zeros((batch, steps, NUM_VIEWS, f), np.float32),
            view_angles=np.zeros((batch, steps, NUM_VIEWS, VIEW_ANGLE_DIM), np.float32),
            cand_feats=np.zeros((batch, steps, c, f), np.float32),
            cand_angles=np.zeros((batch, steps, c, EDGE_ANGLE_DIM), np.float32),
            cand_mask=np.zeros((batch, steps, c), bool),
            action_inputs=np.zeros((batch, steps, f + EDGE_ANGLE_DIM), np.float32),
            step_mask=np.zeros((batch, steps), bool),
            targets=np.full((batch, steps), IGNORE, np.int64),
        )

    def put(self, rows: np.ndarray, steps: np.ndarray, obs: Observation) -> None:
        """Write K observations at (rows[k], steps[k]) and mark those steps valid."""
        self.views[rows, steps] = obs.views
        self.view_angles[rows, steps] = obs.view_angles
        self.cand_feats[rows, steps] = obs.cand_feats
        self.cand_angles[rows, steps] = obs.cand_angles
        self.cand_mask[rows, steps] = obs.cand_mask
        self.step_mask[rows, steps] = True

    def to_batch(self, input_ids: torch.Tensor, attention_mask: torch.Tensor, device: torch.device) -> NavBatch:
        def t(a: np.ndarray) -> torch.Tensor:
            return torch.from_numpy(a).to(device)

        return NavBatch(
            input_ids=input_ids, attention_mask=attention_mask, views=t(self.views),
            view_angles=t(self.view_angles), cand_feats=t(self.cand_feats), cand_angles=t(self.cand_angles),
            cand_mask=t(self.cand_mask), action_inputs=t(self.action_inputs), step_mask=t(self.step_mask),
        )


def teacher_forced(
    tables: WorldTables, data: InstructionDataset, rows: Sequence[int], max_steps: int, blind: bool
) -> StepRecord:
    """Steps along each item's reference path (truncated to `max_steps`), shortest-path targets."""
    paths = [tables.node_ids(data.items[r].episode.scan, data.items[r].episode.path) for r in rows]
    steps = min(max_steps, max(len(p) for p in paths))
    rec = StepRecord.empty(len(rows), steps, tables)
    flat_b, flat_t, nodes, headings, goals, taken = [], [], [], [], [], []
    for b, (r, path) in enumerate(zip(rows, paths)):
        heading = float(data.items[r].episode.heading)
        for t in range(min(steps, len(path))):
            node = int(path[t])
            action = STOP
            if t + 1 < len(path):
                slot = int(np.flatnonzero(tables.cand_target[node] == path[t + 1])[0])
                action = slot + 1
            flat_b.append(b)
            flat_t.append(t)
            nodes.append(node)
            headings.append(heading)
            goals.append(int(path[-1]))
            taken.append(action)
            if action != STOP:
                heading = float(tables.cand_heading[node, action - 1])
    fb, ft = np.asarray(flat_b), np.asarray(flat_t)
    nodes_a = np.asarray(nodes, dtype=np.int64)
    obs = tables.observe(nodes_a, np.asarray(headings), blind)
    rec.put(fb, ft, obs)
    rec.targets[fb, ft] = tables.teacher_actions(nodes_a, np.asarray(goals, dtype=np.int64))
    moved = np.asarray(taken) != STOP
    nxt = ft + 1 < steps
    keep = moved & nxt
    rec.action_inputs[fb[keep], ft[keep] + 1] = obs.action_inputs(np.asarray(taken))[keep]
    return rec
