"""The two training phases' losses.

Pre-training: teacher forcing along the reference path (cross-entropy against the shortest-path
teacher at each step) plus cross-modal path masking. Fine-tuning: the next action is sampled from
the policy (exploration) and the loss is the cross-entropy against the shortest-path teacher at
every visited node, as in the paper; the teacher-forcing term mixed into it is unmasked (path
masking is a pre-training objective only).
"""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from crossmap_ros.model.cmt import NavBatch
from crossmap_ros.model.interface import NavigationModel
from crossmap_ros.train.data import IGNORE, InstructionDataset, StepRecord, teacher_forced
from crossmap_ros.train.env import NavEnv
from crossmap_ros.train.rollout import rollout


def _masked_ce(logits: torch.Tensor, targets: torch.Tensor, valid: torch.Tensor) -> torch.Tensor:
    """In fp32 whatever precision produced the logits (the loss is never low-precision)."""
    return F.cross_entropy(logits[valid].float(), targets[valid])


def action_loss(model: nn.Module, rec: StepRecord, data: InstructionDataset, rows: np.ndarray,
                device: torch.device) -> torch.Tensor:
    """Mean cross-entropy against the teacher over the valid steps of a record."""
    batch = rec.to_batch(*data.text(rows, device), device)
    targets = torch.from_numpy(rec.targets).to(device)
    return _masked_ce(model(batch).logits, targets, batch.step_mask & (targets != IGNORE))


def pretrain_loss(model: NavigationModel, env: NavEnv, data: InstructionDataset, rows: np.ndarray,
                  device: torch.device, mask_prob: float, mask_weight: float,
                  generator: torch.Generator) -> torch.Tensor:
    """Teacher forcing + (for models that have it) cross-modal path masking, in ONE forward.

    The output at a masked position is scored only on the masked action: its next-action target
    is left out, since both targets would be scored against the same STOP and candidate keys
    (conflicting targets for one vector). Every other step keeps its next-action target, so one
    pass gives both losses at half the cost of two passes.
    """
    rec = teacher_forced(env.tables, data, rows, env.max_steps, env.blind)
    if not (model.supports_path_masking and mask_weight > 0):
        return action_loss(model, rec, data, rows, device)
    batch = rec.to_batch(*data.text(rows, device), device)
    return path_masking_loss(model, batch, torch.from_numpy(rec.targets).to(device), mask_prob, mask_weight,
                             generator)


def path_masking_loss(model: NavigationModel, batch: NavBatch, targets: torch.Tensor, mask_prob: float,
                      mask_weight: float, generator: torch.Generator | None = None) -> torch.Tensor:
    """`pretrain_loss` on an assembled batch (the benchmarks time exactly this)."""
    mask = model.sample_path_mask(batch, targets, mask_prob, generator)
    out = model(batch, mask_actions=mask)
    loss = _masked_ce(out.logits, targets, batch.step_mask & (targets != IGNORE) & ~mask)
    if mask.any():  # position m predicts the masked action a(m-1) = targets[:, m-1]
        previous = torch.cat([torch.full_like(targets[:, :1], IGNORE), targets[:, :-1]], dim=1)
        loss = loss + mask_weight * _masked_ce(out.mask_logits, previous, mask)
    return loss


def finetune_loss(model: nn.Module, env: NavEnv, data: InstructionDataset, rows: np.ndarray,
                  device: torch.device, generator: torch.Generator, teacher_weight: float = 0.0,
                  teacher_mix: float = 0.0) -> torch.Tensor:
    """Sampled rollout, then teacher cross-entropy at every node it visited.

    `teacher_weight` > 0 adds teacher forcing (no path masking) on the same instructions: from a
    weak policy, sampled paths wander for the whole step budget, STOP is rarely a target, and
    sampling alone first unlearns stopping (measured on the embedded world), so the mixture keeps
    that signal. `teacher_mix` > 0 executes the teacher's action at that rate in the rollout (see
    `rollout`).
    """
    return finetune_rollout_loss(model, env, data, rows, device, generator, teacher_weight, teacher_mix)[0]


def finetune_rollout_loss(model: nn.Module, env: NavEnv, data: InstructionDataset, rows: np.ndarray,
                          device: torch.device, generator: torch.Generator, teacher_weight: float = 0.0,
                          teacher_mix: float = 0.0) -> tuple[torch.Tensor, list[dict], StepRecord]:
    """`finetune_loss`, with the rollout's trajectories and record."""
    trajectories, rec = rollout(model, env, data, rows, device, sample=True, generator=generator,
                                record=True, teacher_mix=teacher_mix)
    assert rec is not None
    loss = action_loss(model, rec, data, rows, device)
    if teacher_weight > 0:
        forced = teacher_forced(env.tables, data, rows, env.max_steps, env.blind)
        loss = loss + teacher_weight * action_loss(model, forced, data, rows, device)
    return loss, trajectories, rec
