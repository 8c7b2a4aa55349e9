"""The fast CMT: equal to the straightforward encoder in fp32, and bf16 autocast that runs."""

from __future__ import annotations

import pytest
import torch
from test_model_cmt import random_batch, tiny_config

from crossmap_ros.model.cmt import CrossMapTransformer
from crossmap_ros.model.precision import autocast, check_precision
from crossmap_ros.model.reference import reference_encoder

torch.set_num_threads(1)


@pytest.mark.parametrize("layers", [1, 2, 3])
def test_fast_encoder_equals_reference_in_fp32(layers: int) -> None:
    """CLS-only last layer and per-episode word queries/memory change no output (1e-5)."""
    model = CrossMapTransformer(tiny_config(layers=layers)).eval()
    batch, _ = random_batch()
    fast = model(batch)
    with reference_encoder(model):
        slow = model(batch)
    valid = batch.step_mask
    for a, b in ((fast.logits, slow.logits), (fast.o_a, slow.o_a)):
        torch.testing.assert_close(a[valid], b[valid], atol=1e-5, rtol=0)


def test_fast_step_equals_reference_step() -> None:
    model = CrossMapTransformer(tiny_config()).eval()
    batch, _ = random_batch(lengths=(5, 5, 5))

    def run() -> list[torch.Tensor]:
        text = model.encode_text(batch.input_ids, batch.attention_mask)
        cache, out = None, []
        for t in range(5):
            logits, _, cache = model.step(
                text, batch.views[:, t], batch.view_angles[:, t], batch.cand_feats[:, t],
                batch.cand_angles[:, t], batch.cand_mask[:, t], batch.action_inputs[:, t], cache)
            out.append(logits)
        return out

    fast = run()
    with reference_encoder(model):
        slow = run()
    for a, b in zip(fast, slow):
        torch.testing.assert_close(a, b, atol=1e-5, rtol=0)


def test_bf16_autocast_trains_with_fp32_master_weights() -> None:
    """The step-context scatter used to fail under autocast (index_put between bf16 and fp32)."""
    model = CrossMapTransformer(tiny_config(hidden=32, heads=4)).train()
    batch, targets = random_batch()
    with autocast("bf16", "cpu"):
        mask = model.sample_path_mask(batch, targets, 0.5)
        out = model(batch, mask_actions=mask)
    assert out.logits.dtype == torch.bfloat16
    valid = batch.step_mask & (targets >= 0)
    loss = torch.nn.functional.cross_entropy(out.logits[valid].float(), targets[valid])
    loss.backward()
    params = [p for p in model.parameters() if p.requires_grad]
    assert all(p.dtype == torch.float32 for p in params)
    assert all(p.grad is None or (p.grad.dtype == torch.float32 and torch.isfinite(p.grad).all())
               for p in params)


def test_bf16_inference_agrees_with_fp32() -> None:
    model = CrossMapTransformer(tiny_config()).eval()
    batch, _ = random_batch()
    with torch.no_grad():
        exact = model(batch).logits.softmax(-1)
        with autocast("bf16", "cpu"):
            low = model(batch).logits.float().softmax(-1)
    valid = batch.step_mask
    assert (exact[valid] - low[valid]).abs().max() < 0.05


def test_unknown_or_unavailable_precision_is_refused() -> None:
    with pytest.raises(ValueError, match="unknown precision"):
        check_precision("int4", "cpu")
    with pytest.raises(ValueError, match="fp16 needs a CUDA device"):
        check_precision("fp16", "cpu")


def test_trailing_padding_columns_change_nothing() -> None:
    """A batch padded to 42 tokens and the same batch cut to its longest instruction agree."""
    model = CrossMapTransformer(tiny_config()).eval()
    batch, _ = random_batch()
    longest = int(batch.attention_mask.sum(1).max())
    cut = type(batch)(**{**vars(batch), "input_ids": batch.input_ids[:, :longest],
                         "attention_mask": batch.attention_mask[:, :longest]})
    assert model.encode_text(batch.input_ids, batch.attention_mask).states.shape[1] == longest
    valid = batch.step_mask
    torch.testing.assert_close(model(batch).logits[valid], model(cut).logits[valid], atol=1e-6, rtol=0)
