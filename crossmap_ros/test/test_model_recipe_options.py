"""The model options of issue 24, item 2: N(0, init_std) initialisation and view-feature
normalisation by the train split's statistics (stored in the checkpoint, applied inside the model,
so every loader and the robot's step use them), with the defaults building the models of before."""

from __future__ import annotations

import dataclasses
import hashlib
import json
from pathlib import Path

import numpy as np
import pytest
import torch
from train_worlds import FEATURE_DIM, make_grid_world

from crossmap_ros.model.checkpoint import CheckpointError, load_model, save_checkpoint
from crossmap_ros.model.cmt import NavBatch
from crossmap_ros.model.config import CMTConfig, Seq2SeqConfig
from crossmap_ros.model.language import load_minilm_embeddings
from crossmap_ros.model.policy_loader import load_policy
from crossmap_ros.train import env as env_module
from crossmap_ros.train.config import TrainConfig, build_model, model_config, view_statistics
from crossmap_ros.train.training_world import TrainingWorld

torch.set_num_threads(1)

BEFORE = {"cmt": "e56c70093078d2eabe99bcc7ff15cbed8a726c053db0c9d2de3706e4b6ca6dfa",
          "seq2seq": "46821d083f22c18e624f60a1e6fe2bf42f7c967785f408cbac6de7faade2c762"}
"""sha256 of the seeded tiny models' state_dicts (names and float32 bytes) at commit d75cffe,
before these options existed (torch 2.13.0 CPU, the pinned MiniLM package). A deliberate change of
the models' architecture or default initialisation updates these; nothing else may."""


def _tiny(kind: str, **overrides: object) -> torch.nn.Module:
    torch.manual_seed(0)
    return build_model(kind, model_config(kind, TrainConfig(model_size="tiny", model_overrides=overrides), FEATURE_DIM))


def _digest(model: torch.nn.Module) -> str:
    digest = hashlib.sha256()
    for name, tensor in model.state_dict().items():
        digest.update(name.encode())
        digest.update(tensor.detach().contiguous().numpy().tobytes())
    return digest.hexdigest()


@pytest.mark.parametrize("kind", ["cmt", "seq2seq"])
def test_the_defaults_build_the_models_of_before_bit_for_bit(kind: str) -> None:
    model = _tiny(kind)
    assert model.view_norm is None and not any(name.startswith("view_norm") for name in model.state_dict())
    assert _digest(model) == BEFORE[kind]


@pytest.mark.parametrize("config_class", [CMTConfig, Seq2SeqConfig])
@pytest.mark.parametrize(("fields", "problem"), [
    ({"init_std": -0.02}, r"init_std must be a number in \[0, 1\) .*got -0.02"),
    ({"init_std": "0.02"}, "init_std must be a number .*got '0.02'"),
    ({"normalize_features": "yes"}, "normalize_features must be true or false, got 'yes'"),
])
def test_bad_values_are_refused_by_name(config_class: type, fields: dict, problem: str) -> None:
    with pytest.raises(ValueError, match=rf"{config_class.__name__}: {problem}"):
        config_class(view_dim=FEATURE_DIM, **fields)


def test_old_configs_read_as_the_defaults() -> None:
    config = model_config("cmt", TrainConfig(model_size="tiny"), FEATURE_DIM).to_dict()
    old = {k: v for k, v in config.items() if k not in ("init_std", "normalize_features")}
    assert CMTConfig.from_dict(old) == CMTConfig.from_dict(config)


# ----- initialisation ---------------------------------------------------------------------------
def _small(kind: str, **overrides: object) -> torch.nn.Module:
    """The CPU preset (hidden 128, ff 512): Linear weights large enough to measure a std."""
    torch.manual_seed(0)
    return build_model(kind, model_config(kind, TrainConfig(model_size="small", model_overrides=overrides), 32))


def test_init_std_draws_linear_and_embedding_weights_from_n_0_std() -> None:
    model = _small("cmt", init_std=0.02)
    minilm = load_minilm_embeddings()
    checked = 0
    for name, module in model.named_modules():
        if name.startswith("words.") and name != "words.proj":
            continue  # the pretrained MiniLM parts, below
        if isinstance(module, (torch.nn.Linear, torch.nn.Embedding)):
            weight = module.weight.detach()
            if weight.numel() >= 2000:
                assert float(weight.std()) == pytest.approx(0.02, rel=0.06), name
                assert abs(float(weight.mean())) < 0.002, name
                checked += 1
            if isinstance(module, torch.nn.Linear):
                assert not module.bias.any(), name
        elif isinstance(module, torch.nn.LayerNorm):
            assert torch.equal(module.weight, torch.ones_like(module.weight)) and not module.bias.any(), name
    assert checked >= 15  # every projection, attention and feed-forward layer, and action_pos
    # MiniLM's tables are never re-initialised (the frozen word table, its positions and norm)
    assert torch.equal(model.words.word.weight, minilm["word"])
    assert torch.equal(model.words.position.weight, minilm["position"][:42] + minilm["token_type"][0])
    assert torch.equal(model.words.norm.weight, minilm["ln_weight"])
    assert float(model.words.proj.weight.detach().std()) == pytest.approx(0.02, rel=0.06)  # the projection is new


def test_init_std_leaves_the_lstms_and_changes_the_linears_of_seq2seq() -> None:
    default, normal = _small("seq2seq"), _small("seq2seq", init_std=0.02)
    assert torch.equal(default.encoder.weight_ih_l0, normal.encoder.weight_ih_l0)  # drawn before, kept
    assert torch.equal(default.decoder.weight_hh, normal.decoder.weight_hh)
    assert float(normal.out.weight.detach().std()) == pytest.approx(0.02, rel=0.06) and not normal.out.bias.any()
    assert float(default.out.weight.detach().std()) == pytest.approx((3 * 512) ** -0.5, rel=0.05)  # U(+-1/sqrt(512))


def test_init_std_without_pretrained_words_draws_the_word_table_too() -> None:
    model = _small("cmt", init_std=0.05, pretrained_words=False, freeze_words=False)
    assert float(model.words.word.weight.detach().std()) == pytest.approx(0.05, rel=0.01)


# ----- feature normalisation ----------------------------------------------------------------------
@pytest.fixture(scope="module")
def grid(tmp_path_factory: pytest.TempPathFactory) -> TrainingWorld:
    return TrainingWorld.load(make_grid_world(tmp_path_factory.mktemp("grid")), ("train", "val_seen"))


def test_view_statistics_are_the_train_scans_nodes(grid: TrainingWorld, monkeypatch: pytest.MonkeyPatch) -> None:
    tables = grid.tables
    train_nodes = [i for i, (scan, _) in enumerate(tables.keys) if scan in ("g0", "g1")]  # make_grid_world's
    views = tables.panoramas(np.asarray(train_nodes)).reshape(-1, FEATURE_DIM).astype(np.float64)
    mean, std = view_statistics(grid)
    assert mean.dtype == std.dtype == np.float32 and mean.shape == std.shape == (FEATURE_DIM,)
    np.testing.assert_allclose(mean, views.mean(0), rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(std, views.std(0), rtol=1e-6)
    monkeypatch.setattr(env_module, "STATISTICS_CHUNK", 3 * 36 * FEATURE_DIM)  # merged over chunks of 3 nodes
    chunked = tables.view_statistics(["g0", "g1"])
    np.testing.assert_allclose(chunked[0], mean, rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(chunked[1], std, rtol=1e-6)
    with pytest.raises(KeyError, match="no nodes of scan"):
        tables.view_statistics(["nowhere"])


def test_a_constant_channel_is_centred_not_divided_by_zero(grid: TrainingWorld) -> None:
    tables = dataclasses.replace(grid.tables, features=grid.tables.features.copy())
    tables.features[:, :, 2] = 4.0
    mean, std = tables.view_statistics(["g0"])
    assert mean[2] == 4.0 and std[2] == 1.0


def test_build_model_refuses_normalisation_without_the_world() -> None:
    config = model_config("cmt", TrainConfig(model_size="tiny", model_overrides={"normalize_features": True}),
                          FEATURE_DIM)
    with pytest.raises(ValueError, match="CMTConfig: normalize_features=True needs the training world"):
        build_model("cmt", config)


def _normalized(kind: str, grid: TrainingWorld) -> torch.nn.Module:
    torch.manual_seed(0)
    config = model_config(kind, TrainConfig(model_size="tiny", max_steps=4,
                                            model_overrides={"normalize_features": True}), FEATURE_DIM)
    model = build_model(kind, config, grid)
    mean, std = view_statistics(grid)
    assert np.array_equal(model.view_norm.mean.numpy(), mean) and np.array_equal(model.view_norm.std.numpy(), std)
    g = torch.Generator().manual_seed(1)  # statistics far from 0 and 1, so that applying them shows
    model.view_norm.set_statistics(3 * torch.randn(FEATURE_DIM, generator=g), torch.rand(FEATURE_DIM, generator=g) + 0.2)
    return model.eval()


def _batch(b: int = 2, t: int = 3, c: int = 3) -> NavBatch:
    g = torch.Generator().manual_seed(2)
    f = FEATURE_DIM
    return NavBatch(torch.randint(1000, 2000, (b, 6), generator=g), torch.ones(b, 6, dtype=torch.bool),
                    torch.randn(b, t, 36, f, generator=g), torch.randn(b, t, 36, 4, generator=g),
                    torch.randn(b, t, c, f, generator=g), torch.randn(b, t, c, 5, generator=g),
                    torch.ones(b, t, c, dtype=torch.bool), torch.randn(b, t, f + 5, generator=g),
                    torch.ones(b, t, dtype=torch.bool))


@pytest.mark.parametrize("kind", ["cmt", "seq2seq"])
def test_normalisation_applies_to_views_candidates_and_action_features(kind: str, grid: TrainingWorld) -> None:
    """The normalised model on raw inputs = the same weights without normalisation on inputs
    standardised by hand (views, candidates, the first F channels of the action tokens)."""
    model = _normalized(kind, grid)
    plain = build_model(kind, dataclasses.replace(model.config, normalize_features=False)).eval()
    plain.load_state_dict({k: v for k, v in model.state_dict().items() if not k.startswith("view_norm.")})
    mean, std = model.view_norm.mean, model.view_norm.std
    raw = _batch()
    actions = raw.action_inputs.clone()
    actions[..., :FEATURE_DIM] = (actions[..., :FEATURE_DIM] - mean) / std
    by_hand = dataclasses.replace(raw, views=(raw.views - mean) / std, cand_feats=(raw.cand_feats - mean) / std,
                                  action_inputs=actions)
    with torch.no_grad():
        out, expected = model(raw), plain(by_hand)
    torch.testing.assert_close(out.logits, expected.logits, rtol=1e-5, atol=1e-5)
    torch.testing.assert_close(out.o_a, expected.o_a, rtol=1e-5, atol=1e-5)
    with torch.no_grad():
        assert not torch.allclose(out.logits, plain(raw).logits, atol=1e-3)  # the statistics matter
    if kind == "cmt":  # the speaker's o_a of a path's action tokens
        torch.testing.assert_close(model.action_features(raw.action_inputs, raw.step_mask),
                                   plain.action_features(actions, raw.step_mask), rtol=1e-5, atol=1e-5)


@pytest.mark.parametrize("kind", ["cmt", "seq2seq"])
def test_saved_and_loaded_normalisation_gives_identical_outputs(kind: str, grid: TrainingWorld,
                                                                tmp_path: Path) -> None:
    model = _normalized(kind, grid)
    path = save_checkpoint(tmp_path / kind, model)
    loaded = load_policy(path).model
    assert torch.equal(loaded.view_norm.mean, model.view_norm.mean)
    assert torch.equal(loaded.view_norm.std, model.view_norm.std)
    batch = _batch()
    with torch.no_grad():
        assert torch.equal(loaded(batch).logits, model(batch).logits)
    # a config that asks for normalisation with weights that lack the statistics is refused by name
    weights = {k: v for k, v in model.state_dict().items() if not k.startswith("view_norm.")}
    stripped = save_checkpoint(tmp_path / "stripped", build_model(kind, dataclasses.replace(
        model.config, normalize_features=False)))
    from safetensors.torch import save_file

    save_file(weights, str(stripped / "model.safetensors"))
    meta = json.loads((stripped / "config.json").read_text())
    meta["config"]["normalize_features"] = True
    del meta["weights_sha256"]
    (stripped / "config.json").write_text(json.dumps(meta))
    with pytest.raises(CheckpointError, match="weights lack tensor 'view_norm.mean'"):
        load_model(stripped)


def test_a_checkpoint_from_before_the_options_still_loads(tmp_path: Path) -> None:
    """config.json without init_std and normalize_features, weights without view_norm buffers."""
    model = _tiny("cmt")
    path = save_checkpoint(tmp_path / "old", model)
    meta = json.loads((path / "config.json").read_text())
    for field in ("init_std", "normalize_features"):
        del meta["config"][field]
    (path / "config.json").write_text(json.dumps(meta))
    loaded = load_policy(path).model
    assert loaded.view_norm is None and loaded.config == model.config
    batch = _batch()
    with torch.no_grad():
        assert torch.equal(loaded(batch).logits, model.eval()(batch).logits)
