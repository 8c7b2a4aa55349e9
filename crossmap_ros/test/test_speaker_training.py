"""CMS training pieces on a tiny world: o_a features, alternating-mask loss goes down, decoding."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from train_worlds import make_grid_world

from crossmap_ros.model.describe import path_action_tokens, path_scenes
from crossmap_ros.model.language import InstructionTokenizer
from crossmap_ros.model.scene import scene_dim
from crossmap_ros.model.speaker import CrossMapSpeaker
from crossmap_ros.train.config import TrainConfig, build_model, model_config
from crossmap_ros.train.data import InstructionDataset
from crossmap_ros.train.env import WorldTables
from crossmap_ros.train.speaker.training import (
    CMTPathFeatures, generate_instructions, mode_for, path_record, speaker_batch, speaker_config, speaker_loss,
)
from crossmap_ros.world.world import World

torch.set_num_threads(1)


@pytest.fixture(scope="module")
def setup(tmp_path_factory: pytest.TempPathFactory):
    world = World.load(make_grid_world(tmp_path_factory.mktemp("grid")))
    tables = WorldTables.build(world)
    tok = InstructionTokenizer()
    data = InstructionDataset.build(world.split("train"), tok)
    torch.manual_seed(0)
    cmt = build_model("cmt", model_config("cmt", TrainConfig(model_size="tiny", max_steps=8), tables.feature_dim))
    return world, tables, tok, data, cmt


def test_path_tokens_match_training_walk(setup) -> None:
    """describe's action tokens equal those of a teacher-forced walk of the same path and heading."""
    world, tables, _, data, _ = setup
    rec = path_record(tables, data, [0, 5], max_steps=8)
    for b, row in enumerate([0, 5]):
        ep = data.items[row].episode
        tokens = path_action_tokens(world.graphs[ep.scan], world.features, ep.path, ep.heading)
        np.testing.assert_allclose(tokens, rec.action_inputs[b, : len(ep.path)], atol=1e-6)


def test_node_scenes_match_between_training_and_describing(setup) -> None:
    """A scene speaker's training batch appends the same node scenes that describe reads, zero
    where padded; the goal's scene holds what the goal sees (its views' max)."""
    world, tables, _, data, cmt = setup
    rows = [0, 5]
    rec = path_record(tables, data, rows, max_steps=8)
    batch = speaker_batch(CMTPathFeatures(cmt), rec, data, rows, torch.device("cpu"), scene=True)
    assert batch.features.shape[-1] == cmt.config.hidden + scene_dim(tables.feature_dim)
    for b, row in enumerate(rows):
        ep = data.items[row].episode
        scenes = path_scenes(world.graphs[ep.scan], world.features, ep.path)
        np.testing.assert_allclose(batch.features[b, : len(ep.path), cmt.config.hidden:].numpy(), scenes, atol=1e-6)
        goal_views = world.features.get(ep.scan, ep.path[-1])
        np.testing.assert_allclose(scenes[-1, tables.feature_dim:], goal_views.max(axis=0), atol=1e-6)
        assert (batch.features[b, len(ep.path):, cmt.config.hidden:] == 0).all()


def test_o_a_features_ignore_padding_and_do_not_train_the_cmt(setup) -> None:
    _, tables, _, data, cmt = setup
    cmt.train()
    rec = path_record(tables, data, [0, 1, 2], max_steps=8)
    feats = CMTPathFeatures(cmt)(torch.from_numpy(rec.action_inputs), torch.from_numpy(rec.step_mask))
    assert cmt.training and not feats.requires_grad
    assert feats.shape == (3, rec.step_mask.shape[1], cmt.config.hidden)
    assert (feats[torch.from_numpy(~rec.step_mask)] == 0).all()


def test_speaker_loss_decreases_with_alternating_masks(setup) -> None:
    _, tables, tok, data, cmt = setup
    rows = np.arange(4)
    batch = speaker_batch(CMTPathFeatures(cmt), path_record(tables, data, rows, 8), data, rows,
                          torch.device("cpu"))
    torch.manual_seed(0)
    speaker = CrossMapSpeaker(speaker_config("tiny", cmt.config.hidden, 8))
    opt = torch.optim.Adam(speaker.parameters(), lr=1e-2)
    gen = torch.Generator().manual_seed(0)
    assert [mode_for(i, True) for i in range(4)] == ["causal", "bidirectional"] * 2
    assert {mode_for(i, False) for i in range(4)} == {"causal"}
    losses = {"causal": [], "bidirectional": []}
    for i in range(20):
        mode = mode_for(i, True)
        loss = speaker_loss(speaker, batch, mode, gen)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        losses[mode].append(float(loss.item()))
    for curve in losses.values():
        assert np.mean(curve[-3:]) < 0.6 * np.mean(curve[:3])
    texts = generate_instructions(speaker, tok, batch.features, batch.path_mask, beam_size=2)
    assert len(texts) == 4 and all(isinstance(t, str) and t for t in texts)
