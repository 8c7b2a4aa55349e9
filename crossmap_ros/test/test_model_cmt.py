"""CrossMap Transformer: shapes, masks, KV-cache equivalence, path masking, a tiny overfit."""

from __future__ import annotations

import pytest
import torch

from crossmap_ros.model.cmt import CrossMapTransformer, NavBatch
from crossmap_ros.model.config import CMTConfig
from crossmap_ros.train.losses import path_masking_loss

torch.set_num_threads(1)
F_DIM = 12


def tiny_config(**kw) -> CMTConfig:
    base = dict(
        view_dim=F_DIM, hidden=32, heads=4, ff_dim=64, max_actions=8, vocab_size=120,
        word_dim=24, pretrained_words=False,
    )
    return CMTConfig(**{**base, **kw})


def random_batch(
    b: int = 3, t: int = 5, c: int = 4, lengths=(5, 3, 1), seed: int = 0, vocab: int = 120
) -> tuple[NavBatch, torch.Tensor]:
    """A padded random batch and valid targets (0..C, -100 on padded steps)."""
    g = torch.Generator().manual_seed(seed)
    n_tok = torch.randint(3, 42, (b,), generator=g)
    ids = torch.randint(1, vocab, (b, 42), generator=g)
    amask = torch.arange(42)[None] < n_tok[:, None]
    ids = ids.masked_fill(~amask, 0)
    step_mask = torch.arange(t)[None] < torch.tensor(lengths)[:, None]
    n_cand = torch.randint(1, c + 1, (b, t), generator=g)
    cand_mask = (torch.arange(c)[None, None] < n_cand[..., None]) & step_mask[..., None]
    targets = torch.where(
        step_mask, (torch.rand(b, t, generator=g) * (n_cand + 1)).long().clamp(max=c), -100
    )
    last = torch.tensor(lengths) - 1
    targets[torch.arange(b), last] = 0  # each episode ends with STOP
    actions = torch.randn(b, t, F_DIM + 5, generator=g)
    actions[:, 0] = 0
    batch = NavBatch(
        input_ids=ids, attention_mask=amask,
        views=torch.randn(b, t, 36, F_DIM, generator=g),
        view_angles=torch.randn(b, t, 36, 4, generator=g),
        cand_feats=torch.randn(b, t, c, F_DIM, generator=g),
        cand_angles=torch.randn(b, t, c, 5, generator=g),
        cand_mask=cand_mask, action_inputs=actions, step_mask=step_mask,
    )
    return batch, targets


def test_shapes_and_candidate_masks() -> None:
    model = CrossMapTransformer(tiny_config()).eval()
    batch, _ = random_batch()
    out = model(batch)
    assert out.logits.shape == (3, 5, 5) and out.o_a.shape == (3, 5, 32)
    assert out.mask_logits is None
    valid = batch.step_mask
    assert torch.isfinite(out.logits[..., 0][valid]).all()
    padded = ~batch.cand_mask
    assert torch.isneginf(out.logits[..., 1:][padded]).all()
    assert torch.isfinite(out.logits[..., 1:][batch.cand_mask]).all()
    probs = out.logits[valid].softmax(-1)
    assert (probs[..., 1:][padded[valid]] == 0).all()
    assert probs.argmax(-1).lt(1 + batch.cand_mask[valid].sum(-1)).all()


DECODERS = [{}, {"word_attention": True}, {"word_attention": True, "word_attention_layer": 1}]


@pytest.mark.parametrize("decoder", DECODERS)
def test_padding_does_not_change_valid_steps(decoder: dict) -> None:
    """Episode 1 (length 3) alone must give the same outputs as inside the padded batch."""
    model = CrossMapTransformer(tiny_config(**decoder)).eval()
    batch, _ = random_batch()
    full = model(batch).logits[1, :3]
    one = NavBatch(
        **{k: v[1:2] if k in ("input_ids", "attention_mask") else v[1:2, :3]
           for k, v in vars(batch).items()}
    )
    torch.testing.assert_close(model(one).logits[0], full, atol=1e-5, rtol=0)


@pytest.mark.parametrize("decoder", DECODERS)
def test_step_by_step_equals_teacher_forced(decoder: dict) -> None:
    model = CrossMapTransformer(tiny_config(**decoder)).eval()
    batch, _ = random_batch(seed=3)
    with torch.no_grad():
        full = model(batch)
        text = model.encode_text(batch.input_ids, batch.attention_mask)
        cache = None
        for t in range(batch.step_mask.shape[1]):
            logits, o_a, cache = model.step(
                text, batch.views[:, t], batch.view_angles[:, t], batch.cand_feats[:, t],
                batch.cand_angles[:, t], batch.cand_mask[:, t], batch.action_inputs[:, t], cache,
            )
            valid = batch.step_mask[:, t]
            torch.testing.assert_close(
                logits[valid].softmax(-1), full.logits[valid, t].softmax(-1), atol=1e-5, rtol=0
            )
            torch.testing.assert_close(o_a, full.o_a[:, t], atol=1e-5, rtol=0)
            assert cache.length == t + 1


def test_action_features_are_forward_o_a_of_the_action_tokens_alone() -> None:
    """The speaker's input: o_a of the action tokens, equal to forward's for any instruction and
    panorama, zero at padded steps, in eval mode without gradient; the training mode survives."""
    model = CrossMapTransformer(tiny_config()).train()
    batch, _ = random_batch(seed=4)
    o_a = model.action_features(batch.action_inputs, batch.step_mask)
    assert model.training and not o_a.requires_grad
    other, _ = random_batch(seed=9)  # another instruction and other panoramas, same actions
    other.action_inputs, other.step_mask = batch.action_inputs, batch.step_mask
    with torch.no_grad():
        want = model.eval()(other).o_a
    valid = batch.step_mask
    torch.testing.assert_close(o_a[valid], want[valid], atol=1e-5, rtol=0)
    assert not o_a[~valid].any()


def test_trainable_action_features_carry_gradient_into_the_first_action_layer() -> None:
    """DBT's mutual training: o_a with trainable=True is forward's o_a (same mode) with a graph
    into action_in / action_layer1, and nothing past o_a (no environment dropout on it)."""
    model = CrossMapTransformer(tiny_config(dropout=0.0, env_dropout=0.0)).train()
    batch, _ = random_batch(seed=4)
    o_a = model.action_features(batch.action_inputs, batch.step_mask, trainable=True)
    assert model.training and o_a.requires_grad
    want = model(batch).o_a.detach()
    torch.testing.assert_close(o_a[batch.step_mask], want[batch.step_mask], atol=1e-5, rtol=0)
    o_a.sum().backward()
    assert any(p.grad is not None and p.grad.abs().sum() > 0 for p in model.action_layer1.parameters())
    assert all(p.grad is None for p in model.action_layer2.parameters())


def test_word_attention_is_an_option_that_trains() -> None:
    """Off: no extra parameters (the paper's model, old checkpoints load). On: the decoder's word
    cross-attention gets gradient from the action loss, and an old config dict without the field
    still loads, as off."""
    plain = CrossMapTransformer(tiny_config())
    assert plain.word_attention is None
    assert not any(name.startswith("word_attention") for name in plain.state_dict())
    model = CrossMapTransformer(tiny_config(word_attention=True)).train()
    batch, targets = random_batch(seed=5)
    logits = model(batch).logits
    torch.nn.functional.cross_entropy(logits.flatten(0, 1), targets.flatten(), ignore_index=-100).backward()
    grads = [p.grad for p in model.word_attention.parameters()]
    assert all(g is not None for g in grads) and sum(float(g.abs().sum()) for g in grads) > 0
    old = {k: v for k, v in tiny_config().to_dict().items() if not k.startswith("word_attention")}
    assert CMTConfig.from_dict(old).word_attention is False
    assert CMTConfig.from_dict(old).word_attention_layer == 2


def test_word_attention_layer_1_lets_later_steps_see_what_earlier_ones_read() -> None:
    """Perturb only step 0's word read: at layer 1 (before the second causal layer) step 1's
    logits change, as its self-attention sees step 0; at layer 2 (after it) they do not."""
    batch, _ = random_batch(seed=7)
    changed = {}
    for layer in (1, 2):
        model = CrossMapTransformer(tiny_config(word_attention=True, word_attention_layer=layer)).eval()
        with torch.no_grad():
            before = model(batch).logits
            original = model.word_attention.cross_from

            def perturbed(y, *rest):
                out = original(y, *rest)
                noise = torch.randn(out[:, :1].shape, generator=torch.Generator().manual_seed(1))
                return torch.cat([out[:, :1] + noise, out[:, 1:]], dim=1)

            model.word_attention.cross_from = perturbed
            after = model(batch).logits
        valid = batch.step_mask[:, 1]
        assert not torch.allclose(after[:, 0], before[:, 0])
        changed[layer] = not torch.allclose(after[valid, 1], before[valid, 1], atol=1e-6)
    assert changed == {1: True, 2: False}
    with pytest.raises(ValueError, match="word_attention_layer must be 1 or 2"):
        tiny_config(word_attention=True, word_attention_layer=3)


def test_step_beyond_max_actions_raises() -> None:
    model = CrossMapTransformer(tiny_config(max_actions=2)).eval()
    batch, _ = random_batch(t=3, lengths=(3, 3, 3))
    with pytest.raises(ValueError, match="max_actions"):
        model(batch)


def test_masked_path_loss_definition() -> None:
    model = CrossMapTransformer(tiny_config()).eval()
    batch, targets = random_batch(seed=5)
    mask = model.sample_path_mask(batch, targets, 0.5, torch.Generator().manual_seed(0))
    assert not mask[:, 0].any() and not mask[~batch.step_mask].any()
    assert (targets[:, :-1][mask[:, 1:]] >= 1).all()
    out = model(batch, mask_actions=mask)
    # mask_logits[:, m] ranges over the options of step m-1
    for b, m in mask.nonzero().tolist():
        assert torch.isneginf(out.mask_logits[b, m, 1:]).eq(~batch.cand_mask[b, m - 1]).all()
    # masking position m changes nothing before m (causal)
    plain = model(batch)
    first = mask.float().argmax(1)
    for b in range(3):
        if mask[b].any():
            torch.testing.assert_close(
                out.logits[b, : first[b]], plain.logits[b, : first[b]], atol=1e-5, rtol=0
            )


def test_the_path_masking_loss_that_trains_is_pinned() -> None:
    """train/losses.path_masking_loss, by hand: teacher cross-entropy at every valid unmasked step,
    plus mask_weight times the cross-entropy of each masked position m against the action taken at
    step m-1 (targets[:, m-1]) over step m-1's options."""
    model = CrossMapTransformer(tiny_config()).eval()
    batch, targets = random_batch(seed=5)
    mask = model.sample_path_mask(batch, targets, 0.5, torch.Generator().manual_seed(0))
    assert mask.any() and (targets[:, 1:] != targets[:, :-1]).any()  # the labels' shift matters here
    out = model(batch, mask_actions=mask)
    ce = torch.nn.functional.cross_entropy
    plain = batch.step_mask & (targets != -100) & ~mask
    rows, steps = mask.nonzero(as_tuple=True)
    expected = ce(out.logits[plain], targets[plain]) + 0.7 * ce(out.mask_logits[rows, steps], targets[rows, steps - 1])
    loss = path_masking_loss(model, batch, targets, 0.5, 0.7, torch.Generator().manual_seed(0))
    torch.testing.assert_close(loss, expected, atol=1e-6, rtol=0)
    unshifted = ce(out.logits[plain], targets[plain]) + 0.7 * ce(out.mask_logits[rows, steps], targets[rows, steps])
    assert not torch.isclose(loss, unshifted)  # labelling the masked position with its own step's target


def test_path_mask_is_plain_bernoulli_over_eligible_positions() -> None:
    """No forced mask: mask_prob 0 masks nothing, and the rate over many draws is mask_prob."""
    model = CrossMapTransformer(tiny_config()).eval()
    batch, targets = random_batch(seed=5)
    eligible = torch.zeros_like(batch.step_mask)
    eligible[:, 1:] = batch.step_mask[:, 1:] & (targets[:, :-1] >= 1)
    assert eligible.any()
    assert not model.sample_path_mask(batch, targets, 0.0, torch.Generator().manual_seed(0)).any()
    g = torch.Generator().manual_seed(1)
    draws = torch.stack([model.sample_path_mask(batch, targets, 0.2, g) for _ in range(2000)])
    assert not draws[:, ~eligible].any()
    assert draws[:, eligible].float().mean().item() == pytest.approx(0.2, abs=0.02)


def test_tiny_overfit_with_env_dropout() -> None:
    torch.manual_seed(0)
    model = CrossMapTransformer(tiny_config(dropout=0.0, env_dropout=0.4)).train()
    batch, targets = random_batch(seed=1)
    opt = torch.optim.Adam(model.parameters(), lr=3e-3)

    def loss_fn() -> torch.Tensor:  # teacher forcing + path masking, as pre-training trains
        return path_masking_loss(model, batch, targets, 0.3, 1.0)

    first = loss_fn().item()
    for _ in range(60):
        opt.zero_grad()
        loss = loss_fn()
        loss.backward()
        opt.step()
    model.eval()
    with torch.no_grad():
        final = torch.nn.functional.cross_entropy(
            model(batch).logits.flatten(0, 1), targets.flatten()
        ).item()
    assert final < 0.5 * first, (first, final)


def test_frozen_projected_words() -> None:
    model = CrossMapTransformer(tiny_config(freeze_words=True))
    assert not model.words.word.weight.requires_grad
    assert isinstance(model.words.proj, torch.nn.Linear)


def test_paper_config_size() -> None:
    cfg = CMTConfig.paper(2048)
    assert (cfg.layers, cfg.hidden, cfg.heads, cfg.ff_dim) == (2, 384, 12, 1534)
    with torch.device("meta"):
        n = sum(p.numel() for p in CrossMapTransformer(cfg, pretrained_words=False).parameters())
    assert 26e6 < n < 29e6, n


def test_config_round_trip_and_validation() -> None:
    cfg = CMTConfig.small(64)
    assert CMTConfig.from_dict(cfg.to_dict()) == cfg
    with pytest.raises(ValueError, match="unknown field.*bogus"):
        CMTConfig.from_dict({**cfg.to_dict(), "bogus": 1})
    d = cfg.to_dict()
    del d["view_dim"]
    with pytest.raises(ValueError, match="missing field.*view_dim"):
        CMTConfig.from_dict(d)
    with pytest.raises(ValueError, match="multiple of heads"):
        CMTConfig(view_dim=8, hidden=30, heads=4)
