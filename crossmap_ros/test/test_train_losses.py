"""The training losses' targets: path masking without conflicting targets, and only in pre-training."""

from __future__ import annotations

import numpy as np
import pytest
import torch
import torch.nn.functional as F
from train_worlds import tiny_cmt_on_grid

from crossmap_ros.train.data import IGNORE, InstructionDataset, teacher_forced
from crossmap_ros.train.env import NavEnv
from crossmap_ros.train.losses import finetune_loss, pretrain_loss

torch.set_num_threads(1)


@pytest.fixture(scope="module")
def setup(tmp_path_factory: pytest.TempPathFactory) -> tuple[NavEnv, InstructionDataset, torch.nn.Module]:
    return tiny_cmt_on_grid(tmp_path_factory.mktemp("grid"), max_steps=8)


def test_masked_positions_carry_only_the_masked_action_target(setup) -> None:
    """pretrain_loss = next-action CE over the UNMASKED valid steps + w * masked-action CE."""
    env, data, model = setup
    rows = np.arange(8)
    loss = pretrain_loss(model, env, data, rows, torch.device("cpu"), 1.0, 0.5,
                         torch.Generator().manual_seed(3))
    rec = teacher_forced(env.tables, data, rows, env.max_steps, env.blind)
    batch = rec.to_batch(*data.text(rows, torch.device("cpu")), torch.device("cpu"))
    targets = torch.from_numpy(rec.targets)
    mask = model.sample_path_mask(batch, targets, 1.0, torch.Generator().manual_seed(3))
    assert mask.any() and mask.sum() < (targets != IGNORE).sum()  # mask_prob 1: every eligible step
    with torch.no_grad():
        out = model(batch, mask_actions=mask)
    nav = batch.step_mask & (targets != IGNORE) & ~mask
    previous = torch.cat([torch.full_like(targets[:, :1], IGNORE), targets[:, :-1]], dim=1)
    want = (F.cross_entropy(out.logits[nav], targets[nav])
            + 0.5 * F.cross_entropy(out.mask_logits[mask], previous[mask]))
    torch.testing.assert_close(loss.detach(), want, atol=1e-5, rtol=0)


def test_finetuning_teacher_term_is_teacher_forcing_without_masking(setup,
                                                                    monkeypatch: pytest.MonkeyPatch) -> None:
    """The teacher loss mixed into fine-tuning never masks the path (masking: pre-training only)."""
    env, data, model = setup
    calls: list[int] = []
    real = model.sample_path_mask
    monkeypatch.setattr(model, "sample_path_mask", lambda *a, **k: calls.append(1) or real(*a, **k))
    rows = np.arange(6)
    loss = finetune_loss(model, env, data, rows, torch.device("cpu"), torch.Generator().manual_seed(0),
                         teacher_weight=1.0, teacher_mix=0.5)
    assert torch.isfinite(loss) and calls == []
    pretrain_loss(model, env, data, rows, torch.device("cpu"), 0.5, 1.0, torch.Generator().manual_seed(0))
    assert calls == [1]
