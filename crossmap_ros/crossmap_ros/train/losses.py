"""The two training phases' losses.

Pre-training: teacher forcing along the reference path (cross-entropy against the shortest-path
teacher at each step) plus cross-modal path masking. Fine-tuning: the next action is sampled from
the policy (exploration) and the loss is the cross-entropy against the shortest-path teacher at
every visited node, as in the paper.
"""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from crossmap_ros.train.data import IGNORE, InstructionDataset, StepRecord, teacher_forced
from crossmap_ros.train.env import NavEnv
from crossmap_ros.train.rollout import rollout


def action_loss(model: nn.Module, rec: StepRecord, data: InstructionDataset, rows: np.ndarray,
                device: torch.device) -> tuple[torch.Tensor, object, torch.Tensor]:
    """Mean cross-entropy over valid steps; also returns the batch and targets for extra losses."""
    batch = rec.to_batch(*data.text(rows, device), device)
    targets = torch.from_numpy(rec.targets).to(device)
    logits = model(batch).logits
    valid = batch.step_mask & (targets != IGNORE)
    return F.cross_entropy(logits[valid], targets[valid]), batch, targets


def pretrain_loss(model: nn.Module, env: NavEnv, data: InstructionDataset, rows: np.ndarray,
                  device: torch.device, mask_prob: float, mask_weight: float,
                  generator: torch.Generator) -> torch.Tensor:
    """Teacher forcing + (for models that have it) cross-modal path masking."""
    rec = teacher_forced(env.tables, data, rows, env.max_steps, env.blind)
    loss, batch, targets = action_loss(model, rec, data, rows, device)
    if getattr(model, "supports_path_masking", False) and mask_weight > 0:
        loss = loss + mask_weight * model.masked_path_loss(batch, targets, mask_prob, generator)
    return loss


def finetune_loss(model: nn.Module, env: NavEnv, data: InstructionDataset, rows: np.ndarray,
                  device: torch.device, generator: torch.Generator) -> torch.Tensor:
    """Sampled rollout, then teacher cross-entropy at every node it visited."""
    _, rec = rollout(model, env, data, rows, device, sample=True, generator=generator, record=True)
    assert rec is not None
    return action_loss(model, rec, data, rows, device)[0]
