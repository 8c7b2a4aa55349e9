"""Speaker metrics (rooms on path, identical outputs) and decoding fixes (n-gram blocking, last-position
logits, start heading): eval/speaker_quality.py, model/speaker.py decoding, model/describe.py."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
import torch

from crossmap_ros.eval.speaker_quality import (
    identical_outputs, path_room_types, room_mentions, rooms_on_path, speaker_text_report,
)
from crossmap_ros.model.config import CMTConfig, SpeakerConfig
from crossmap_ros.model.cmt import CrossMapTransformer
from crossmap_ros.model.describe import PathDescriber, path_action_tokens
from crossmap_ros.model.speaker import CrossMapSpeaker, _block_repeats
from crossmap_ros.world.geometry import candidate_angle_features
from crossmap_ros.world.procedural import generate_world
from crossmap_ros.world.procedural.catalog import ROOM_TYPES
from crossmap_ros.world.procedural.rooms import node_room_types
from crossmap_ros.world.world import World

torch.set_num_threads(1)
KW = dict(seed=6, houses=3, paths_per_house=12, val_seen_per_house=3, progress=False)


@pytest.fixture(scope="module")
def world_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("world")
    generate_world(root, **KW)
    return root


def _speaker(action_dim: int, seed: int = 0) -> CrossMapSpeaker:
    torch.manual_seed(seed)
    config = dataclasses.replace(SpeakerConfig.small(action_dim), hidden=32, heads=2, ff_dim=64, layers=1,
                                 pretrained_words=False)
    return CrossMapSpeaker(config, pretrained_words=False).eval()


def test_room_mentions_take_the_longest_name_as_whole_words() -> None:
    text = "Leave the living room, cross the hall and the entrance hall; stop in the hallway by the study."
    assert room_mentions(text) == ["living room", "hallway", "entryway", "hallway", "office"]
    assert room_mentions("walk past the roomba into the bedrooms") == []
    assert room_mentions("go into the sitting room then the washroom") == ["living room", "bathroom"]


def test_rooms_on_path_counts_mentions_of_visited_room_types() -> None:
    texts = ["exit the kitchen and stop in the bedroom", "stop in the garage", "turn left"]
    scores = rooms_on_path(texts, [{"kitchen", "hallway"}, {"garage"}, {"office"}])
    assert scores["rooms_on_path"] == pytest.approx(2 / 3)
    assert scores["room_mentions"] == 3 and scores["instructions_naming_a_room"] == pytest.approx(2 / 3)
    assert np.isnan(rooms_on_path(["turn left"], [{"office"}])["rooms_on_path"])


def test_identical_outputs_is_the_share_of_paths_with_a_shared_text() -> None:
    assert identical_outputs(["Walk ahead.", "walk ahead", "Turn left.", "stop"]) == \
        {"identical_fraction": 0.5, "distinct": 3, "count": 4}
    assert identical_outputs(["a", "b"])["identical_fraction"] == 0.0


def test_node_rooms_and_report_on_a_generated_world(world_dir: Path) -> None:
    world = World.load(world_dir)
    rooms = node_room_types(world_dir)
    assert set(rooms) == set(world.graphs)
    for scan, graph in world.graphs.items():
        assert set(rooms[scan]) == set(graph.nodes) and set(rooms[scan].values()) <= set(ROOM_TYPES)
    episodes = world.split("val_unseen")
    report = speaker_text_report(episodes, [ep.instructions[0] for ep in episodes], rooms)
    # the generator names the rooms it walks through (off-path rooms only as door landmarks)
    assert report["rooms"]["rooms_on_path"] > 0.9 and report["rooms_human"]["rooms_on_path"] > 0.9
    assert report["identical"]["identical_fraction"] == 0.0 and report["text"]["BLEU-4"] > 0.5
    assert path_room_types(episodes[0].path, rooms[episodes[0].scan]) <= set(ROOM_TYPES)


def test_block_repeats_bans_the_token_that_would_repeat_an_ngram() -> None:
    seqs = torch.tensor([[101, 5, 6, 7, 5, 6], [101, 5, 6, 7, 8, 9]])
    logp = torch.zeros(2, 12)
    _block_repeats(logp, seqs, 3, pad_id=0)
    assert torch.isinf(logp[0, 7]) and torch.isinf(logp[0]).sum() == 2  # 7 and the pad target
    assert torch.isinf(logp[1]).sum() == 1  # nothing to repeat: only the pad target


def test_decoding_with_blocking_repeats_no_ngram_and_last_only_logits_match() -> None:
    speaker = _speaker(action_dim=6)
    o_a, mask = torch.randn(3, 4, 6), torch.ones(3, 4, dtype=torch.bool)
    ids = torch.tensor([[101, 2000, 2001, 2002]] * 3)
    full = speaker(o_a, mask, ids, ids != 0)[:, -1]
    last = speaker(o_a, mask, ids, ids != 0, last_only=True)[:, -1]
    assert torch.allclose(full, last, atol=1e-5)
    c = speaker.config
    for beam in (1, 3):
        out = speaker.decode(o_a, mask, beam, max_len=24, no_repeat_ngram=2)
        for row in out.tolist():
            words = [t for t in row[1:] if t not in (c.sep_id, c.pad_id)]
            bigrams = list(zip(words, words[1:]))
            assert len(bigrams) == len(set(bigrams)), row
    plain = speaker.decode(o_a, mask, 1, max_len=24)
    assert torch.equal(plain, speaker.decode(o_a, mask, 1, max_len=24, no_repeat_ngram=0))


def test_unknown_start_heading_is_the_episodes_or_zero_not_the_first_edge(world_dir: Path) -> None:
    world = World.load(world_dir)
    ep = next(e for e in world.split("val_unseen") if len(e.path) > 2)
    graph = world.graphs[ep.scan]
    h, e, d = graph.relative(ep.path[0], ep.path[1])
    tokens = path_action_tokens(graph, world.features, ep.path)
    f = world.features.feature_dim
    assert np.allclose(tokens[1, f:], candidate_angle_features(0.0, [h], [e], [d])[0])
    assert np.allclose(tokens, path_action_tokens(graph, world.features, ep.path, 0.0))
    torch.manual_seed(0)
    cmt = CrossMapTransformer(dataclasses.replace(CMTConfig.small(f), hidden=32, heads=2, ff_dim=64, layers=1,
                                                  pretrained_words=False), pretrained_words=False)
    describer = PathDescriber(_speaker(action_dim=32), cmt)
    assert describer.describe(world, ep.scan, ep.path, beam_size=1) == \
        describer.describe(world, ep.scan, ep.path, beam_size=1, heading=ep.heading)
