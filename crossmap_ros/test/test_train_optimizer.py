"""The optimizer block's options for the transformer (issue 24, item 2): the lr schedule as a pure
function of the update, AdamW without decay on biases, norms and embeddings, and both kept exactly
across a resume, with the defaults unchanged."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
import torch

from crossmap_ros.model.checkpoint import load_optimizer_state, save_checkpoint
from crossmap_ros.train.config import TrainConfig, build_model, model_config, preset
from crossmap_ros.train.dbt.config import DBTConfig
from crossmap_ros.train.run_config import RunConfig
from crossmap_ros.train.speaker.config import SpeakerRunConfig

torch.set_num_threads(1)


def _lrs(config: RunConfig, updates: int) -> list[float]:
    return [config.lr_at(u, updates) for u in range(updates)]


def test_without_a_schedule_the_lr_is_constant() -> None:
    config = RunConfig(lr=3e-4)
    assert set(_lrs(config, 50)) == {3e-4}
    assert config.lr_at(80, 50) == 3e-4  # past the end too (a resume that extends the run)


def test_linear_warm_up_from_zero() -> None:
    config = RunConfig(lr=1e-3, warmup_updates=4)
    assert _lrs(config, 8) == pytest.approx([2.5e-4, 5e-4, 7.5e-4, 1e-3, 1e-3, 1e-3, 1e-3, 1e-3])


@pytest.mark.parametrize("decay", ["linear", "cosine"])
def test_decay_after_warm_up_reaches_the_minimum_at_the_last_update(decay: str) -> None:
    config = RunConfig(lr=1e-3, warmup_updates=10, lr_decay=decay, lr_min_ratio=0.1)
    updates = 110
    assert config.lr_at(9, updates) == config.lr_at(10, updates) == pytest.approx(1e-3)  # the peak, once
    halfway = config.lr_at(60, updates)  # p = 0.5: halfway between the peak and the minimum for both
    assert halfway == pytest.approx(1e-3 * (0.1 + 0.9 * 0.5))
    quarter = config.lr_at(35, updates)  # p = 0.25
    expected = 0.75 if decay == "linear" else 0.5 * (1 + math.cos(math.pi / 4))
    assert quarter == pytest.approx(1e-3 * (0.1 + 0.9 * expected))
    assert config.lr_at(updates, updates) == pytest.approx(1e-4)  # where the curve ends
    assert config.lr_at(updates + 50, updates) == pytest.approx(1e-4)
    lrs = _lrs(config, updates)[10:]
    assert all(a > b for a, b in zip(lrs, lrs[1:]))  # strictly decreasing after warm-up


def test_decay_to_zero_by_default_and_without_warm_up() -> None:
    config = RunConfig(lr=2e-3, lr_decay="cosine")
    assert config.lr_at(0, 100) == 2e-3
    assert config.lr_at(100, 100) == pytest.approx(0.0, abs=1e-12)
    assert config.lr_at(99, 100) > 0.0  # the last step still moves


def test_set_lr_sets_every_group_and_says_what() -> None:
    model = torch.nn.Sequential(torch.nn.Linear(3, 3), torch.nn.LayerNorm(3))
    config = RunConfig(lr=1e-3, warmup_updates=2, optimizer="adamw", weight_decay=0.01)
    optimizer = config.make_optimizer(model)
    assert config.set_lr(optimizer, 0, 10) == pytest.approx(5e-4)
    assert [g["lr"] for g in optimizer.param_groups] == pytest.approx([5e-4, 5e-4])
    with pytest.raises(ValueError, match="update >= 0 and updates > 0"):
        config.lr_at(-1, 10)


@pytest.mark.parametrize(("fields", "problem"), [
    ({"optimizer": "sgd"}, r"optimizer must be one of \('adam', 'adamw'\), got 'sgd'"),
    ({"lr_decay": "exponential"}, r"lr_decay must be one of \('none', 'linear', 'cosine'\), got 'exponential'"),
    ({"warmup_updates": -1}, "warmup_updates must be an integer >= 0, got -1"),
    ({"warmup_updates": 2.5}, "warmup_updates must be an integer >= 0, got 2.5"),
    ({"lr_min_ratio": 1.5}, r"lr_min_ratio must lie in \[0, 1\], got 1.5"),
    ({"lr": 0.0}, "lr must be > 0, got 0.0"),
    ({"weight_decay": -0.01}, "weight_decay must be >= 0, got -0.01"),
    ({"lr_min_ratio": 0.1}, "lr_min_ratio=0.1 does nothing without lr_decay"),
    ({"optimizer": "adamw"}, "optimizer='adamw' with weight_decay=0 is Adam"),
])
def test_every_phase_refuses_a_bad_field_by_name(fields: dict, problem: str) -> None:
    for cls in (TrainConfig, DBTConfig, SpeakerRunConfig):
        with pytest.raises(ValueError, match=rf"{cls.__name__}: {problem}"):
            cls(**fields)
    config = preset("tiny")  # the CLI sets fields on a preset, then validates
    for name, value in fields.items():
        setattr(config, name, value)
    with pytest.raises(ValueError, match=problem):
        config.validate()


def _groups(kind: str) -> tuple[dict[str, bool], torch.nn.Module]:
    model = build_model(kind, model_config(kind, TrainConfig(model_size="tiny"), 8))
    optimizer = RunConfig(optimizer="adamw", weight_decay=0.01).make_optimizer(model)
    assert isinstance(optimizer, torch.optim.AdamW)
    ids = {id(p): group["decay"] for group in optimizer.param_groups for p in group["params"]}
    assert [g["weight_decay"] for g in optimizer.param_groups] == [0.01, 0.0]
    return {name: ids[id(p)] for name, p in model.named_parameters() if id(p) in ids}, model


def test_adamw_decays_weight_matrices_only() -> None:
    decays, model = _groups("cmt")
    trainable = {name for name, p in model.named_parameters() if p.requires_grad}
    assert set(decays) == trainable and "words.word.weight" not in decays  # the frozen MiniLM table
    for name in ("view_in.weight", "action_in.weight", "cand_in.weight", "fuse.weight", "words.proj.weight",
                 "lang_layers.0.self_attn.query.weight", "lang_layers.0.cross_attn.key_value.weight",
                 "action_layer1.ff.fc.weight", "action_layer2.attn.out.weight"):
        assert decays[name], name
    for name in ("view_in.bias", "lang_ln.weight", "lang_ln.bias", "action_layer1.ln_attn.weight",
                 "words.norm.weight", "words.position.weight", "action_pos.weight", "stop", "mask_token",
                 "view_cls", "action_layer1.ff.fc.bias"):
        assert not decays[name], name
    assert all(decays[n] == (model.get_parameter(n).dim() == 2 and n not in ("words.position.weight",
                                                                             "action_pos.weight"))
               for n in decays)


def test_adamw_on_the_lstm_baseline() -> None:
    decays, _ = _groups("seq2seq")
    assert decays["encoder.weight_ih_l0"] and decays["decoder.weight_hh"] and decays["out.weight"]
    assert not decays["encoder.bias_ih_l0"] and not decays["decoder.bias_hh"] and not decays["stop"]


def test_default_is_the_adam_of_before() -> None:
    model = build_model("cmt", model_config("cmt", TrainConfig(model_size="tiny"), 8))
    optimizer = preset("small").make_optimizer(model)
    assert type(optimizer) is torch.optim.Adam and len(optimizer.param_groups) == 1
    group = optimizer.param_groups[0]
    assert "decay" not in group and group["weight_decay"] == 0.0 and group["lr"] == 5e-4
    assert group["params"] == [p for p in model.parameters() if p.requires_grad]


def _tiny_seq2seq() -> torch.nn.Module:
    torch.manual_seed(0)
    return build_model("seq2seq", model_config("seq2seq", TrainConfig(model_size="tiny"), 8))


def _train(config: RunConfig, model: torch.nn.Module, optimizer: torch.optim.Optimizer,
           start: int, stop: int, updates: int) -> None:
    """Steps start..stop-1 of a run of `updates` toward per-update seeded targets."""
    params = [p for p in model.parameters() if p.requires_grad]
    for update in range(start, stop):
        g = torch.Generator().manual_seed(update)
        loss = sum((p - torch.randn(p.shape, generator=g)).pow(2).mean() for p in params)
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        config.set_lr(optimizer, update, updates)
        optimizer.step()


def test_a_resumed_schedule_and_decay_split_continue_exactly(tmp_path: Path) -> None:
    """Save at update 5 of 12, resume into a fresh model and optimizer (apply_adam_settings, then
    set_lr before each step, as the loops do): the weights equal an uninterrupted run's bit for bit,
    with no scheduler state saved."""
    config = RunConfig(lr=1e-2, optimizer="adamw", weight_decay=0.1, warmup_updates=3, lr_decay="cosine",
                       lr_min_ratio=0.1)
    whole = _tiny_seq2seq()
    _train(config, whole, config.make_optimizer(whole), 0, 12, 12)
    first = _tiny_seq2seq()
    first_opt = config.make_optimizer(first)
    _train(config, first, first_opt, 0, 5, 12)
    path = save_checkpoint(tmp_path / "last", first, first_opt)
    second = _tiny_seq2seq()
    second.load_state_dict(first.state_dict())
    second_opt = config.make_optimizer(second)
    load_optimizer_state(path, second_opt)
    config.apply_adam_settings(second_opt)
    _train(config, second, second_opt, 5, 12, 12)
    for name, tensor in whole.state_dict().items():
        assert torch.equal(second.state_dict()[name], tensor), name


def test_save_checkpoint_keeps_the_decay_split(tmp_path: Path) -> None:
    model = build_model("seq2seq", model_config("seq2seq", TrainConfig(model_size="tiny"), 8))
    config = RunConfig(optimizer="adamw", weight_decay=0.05)
    optimizer = config.make_optimizer(model)
    path = save_checkpoint(tmp_path / "ckpt", model, optimizer)
    restored = config.make_optimizer(model)
    for group in restored.param_groups:  # what a resume must not keep: the groups it was built with
        group["weight_decay"] = 0.5
    load_optimizer_state(path, restored)
    config.apply_adam_settings(restored)
    assert [(g["decay"], g["weight_decay"]) for g in restored.param_groups] == [(True, 0.05), (False, 0.0)]
