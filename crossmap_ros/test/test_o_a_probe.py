"""bench/o_a_probe.py: the ridge probe recovers what is linearly there and nothing that is not,
and o_a of a generated world's paths has one row per step."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from crossmap_ros.model.cmt import CrossMapTransformer
from crossmap_ros.model.config import CMTConfig
from crossmap_ros.world.procedural import generate_world
from crossmap_ros.world.world import World

BENCH = Path(__file__).resolve().parents[2] / "bench" / "o_a_probe.py"
_spec = importlib.util.spec_from_file_location("o_a_probe", BENCH)
o_a_probe = sys.modules["o_a_probe"] = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(o_a_probe)
torch.set_num_threads(1)


def test_ridge_r2_is_one_for_a_linear_target_and_near_zero_for_noise() -> None:
    rng = np.random.default_rng(0)
    x, xs = rng.normal(size=(2000, 8)), rng.normal(size=(500, 8))
    w = rng.normal(size=(8, 3))
    assert o_a_probe.ridge_r2((x, x @ w + 1.0), (xs, xs @ w + 1.0)) > 0.999
    noise = o_a_probe.ridge_r2((x, rng.normal(size=(2000, 3))), (xs, rng.normal(size=(500, 3))))
    assert -0.05 < noise < 0.02


@pytest.fixture(scope="module")
def world(tmp_path_factory: pytest.TempPathFactory) -> World:
    root = tmp_path_factory.mktemp("probe_world")
    generate_world(root, seed=3, houses=3, paths_per_house=8, val_seen_per_house=2, progress=False)
    return World.load(root)


def test_raw_tokens_hold_their_own_move_and_o_a_has_a_row_per_step(world: World) -> None:
    paths = o_a_probe.unique_paths(world.split("train"))
    tokens = o_a_probe.path_tokens(world, paths)
    f = world.features.feature_dim
    result = o_a_probe.probe(tokens, tokens, tokens, tokens, f)
    assert result["move angles"] > 0.99 and result["turn side"] > 0.99  # the ridge shrinks a little
    cmt = CrossMapTransformer(CMTConfig(view_dim=f, hidden=16, heads=2, ff_dim=32, max_actions=20, vocab_size=120,
                                        word_dim=16, pretrained_words=False))
    o_a = o_a_probe.o_a_of(cmt, tokens)
    assert [a.shape for a in o_a] == [(len(t), 16) for t in tokens]
    assert set(o_a_probe.probe(o_a, tokens, o_a, tokens, f)) == set(result)


def test_moved_is_zero_for_the_same_input_and_the_relative_distance_otherwise() -> None:
    a = [np.array([[3.0, 4.0], [1.0, 0.0]])]
    assert o_a_probe.moved(a, a) == 0.0
    assert o_a_probe.moved([np.array([[3.0, 4.0], [1.0, 1.0]])], a) == pytest.approx(0.5)  # (0 + 1) / 2
