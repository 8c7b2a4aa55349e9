"""Seq2Seq baseline: same interface as the CMT, step equals forward, learns a fixed batch."""

from __future__ import annotations

import torch
from test_model_cmt import F_DIM, random_batch

from crossmap_ros.model.config import Seq2SeqConfig
from crossmap_ros.model.seq2seq import Seq2SeqAgent

torch.set_num_threads(1)


def tiny() -> Seq2SeqAgent:
    return Seq2SeqAgent(
        Seq2SeqConfig(
            view_dim=F_DIM, hidden=32, dropout=0.0, max_actions=8, vocab_size=120, word_dim=16,
            pretrained_words=False,
        )
    )


def test_shapes_masks_and_step_equivalence() -> None:
    model = tiny().eval()
    batch, _ = random_batch()
    out = model(batch)
    assert out.logits.shape == (3, 5, 5) and out.o_a.shape == (3, 5, 32)
    assert torch.isneginf(out.logits[..., 1:][~batch.cand_mask]).all()
    text = model.encode_text(batch.input_ids, batch.attention_mask)
    cache = None
    for t in range(5):
        logits, _, cache = model.step(
            text, batch.views[:, t], batch.view_angles[:, t], batch.cand_feats[:, t],
            batch.cand_angles[:, t], batch.cand_mask[:, t], batch.action_inputs[:, t], cache,
        )
        torch.testing.assert_close(logits.softmax(-1), out.logits[:, t].softmax(-1), atol=1e-5, rtol=0)


def test_overfits_fixed_batch() -> None:
    torch.manual_seed(0)
    model = tiny().train()
    batch, targets = random_batch(seed=2)
    opt = torch.optim.Adam(model.parameters(), lr=5e-3)
    losses = []
    for _ in range(40):
        opt.zero_grad()
        loss = torch.nn.functional.cross_entropy(
            model(batch).logits.flatten(0, 1), targets.flatten()
        )
        loss.backward()
        opt.step()
        losses.append(loss.item())
    assert losses[-1] < 0.5 * losses[0], losses
