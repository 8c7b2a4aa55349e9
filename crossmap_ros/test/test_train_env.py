"""NavEnv and training data: shortest-path teacher, step tensors, teacher-forced batches, ablations."""

from __future__ import annotations

import numpy as np
import pytest
from train_worlds import make_grid_world

from crossmap_ros.model.language import InstructionTokenizer
from crossmap_ros.train.data import IGNORE, InstructionDataset, epoch_batches, teacher_forced
from crossmap_ros.train.env import STOP, EpisodeStart, NavEnv, WorldTables
from crossmap_ros.world.geometry import candidate_angle_features, view_angle_features, view_index
from crossmap_ros.world.world import World


@pytest.fixture(scope="module")
def world(tmp_path_factory: pytest.TempPathFactory) -> World:
    return World.load(make_grid_world(tmp_path_factory.mktemp("grid")))


@pytest.fixture(scope="module")
def tables(world: World) -> WorldTables:
    return WorldTables.build(world)


def test_teacher_follows_shortest_paths_from_every_node(world: World, tables: WorldTables) -> None:
    """From any node toward any goal, following the teacher walks a shortest path and STOPs there."""
    for scan, graph in world.graphs.items():
        nodes = sorted(graph.nodes)
        starts = [EpisodeStart(f"{a}-{b}", scan, a, 0.0, b) for a in nodes for b in nodes]
        env = NavEnv(tables, max_steps=20)
        env.reset(starts)
        walked = np.zeros(len(starts))
        while not env.done.all():
            actions = env.teacher()
            before = env.node.copy()
            env.step(actions)
            moved = actions != STOP
            walked[moved] += tables.cand_distance[before[moved], actions[moved] - 1]
        for start, path, length in zip(starts, env.paths, walked):
            assert path[-1][0] == start.goal
            assert length == pytest.approx(graph.distance(start.start, start.goal), abs=1e-4)


def test_observation_matches_geometry_contract(world: World, tables: WorldTables) -> None:
    rng = np.random.default_rng(0)
    nodes = rng.integers(0, len(tables.keys), size=12)
    headings = rng.uniform(0, 2 * np.pi, size=12)
    obs = tables.observe(nodes, headings)
    for k, (node, heading) in enumerate(zip(nodes, headings)):
        scan, vp = tables.keys[node]
        graph = world.graphs[scan]
        neighbours = sorted(graph.neighbors(vp))
        rel = [graph.relative(vp, other) for other in neighbours]
        n = len(neighbours)
        np.testing.assert_allclose(obs.view_angles[k], view_angle_features(heading), atol=1e-6)
        np.testing.assert_allclose(obs.cand_angles[k, :n], candidate_angle_features(
            heading, [r[0] for r in rel], [r[1] for r in rel], [r[2] for r in rel]), atol=1e-6)
        feats = world.features.get(scan, vp)
        for j, (h, e, _) in enumerate(rel):
            np.testing.assert_array_equal(obs.cand_feats[k, j], feats[view_index(h, e)])
        assert obs.cand_mask[k].sum() == n and not obs.cand_feats[k, n:].any()


def test_teacher_forced_batch_walks_the_reference_path(world: World, tables: WorldTables) -> None:
    data = InstructionDataset.build(world.split("train"), InstructionTokenizer())
    rows = [0, 1, 5]
    rec = teacher_forced(tables, data, rows, max_steps=10, blind=False)
    for b, r in enumerate(rows):
        path = tables.node_ids(data.items[r].episode.scan, data.items[r].episode.path)
        steps = len(path)
        assert rec.step_mask[b].sum() == steps and (rec.targets[b, steps:] == IGNORE).all()
        assert rec.targets[b, steps - 1] == STOP
        assert not rec.action_inputs[b, 0].any()
        for t in range(steps - 1):
            slot = rec.targets[b, t] - 1
            assert tables.cand_target[path[t], slot] == path[t + 1]
            token = np.concatenate([rec.cand_feats[b, t, slot], rec.cand_angles[b, t, slot]])
            np.testing.assert_array_equal(rec.action_inputs[b, t + 1], token)
        # headings follow the traversed edges
        h = tables.cand_heading[path[0], rec.targets[b, 0] - 1]
        np.testing.assert_allclose(rec.view_angles[b, 1], view_angle_features(h), atol=1e-6)


def test_ablations(world: World, tables: WorldTables) -> None:
    tok = InstructionTokenizer()
    blank = InstructionDataset.build(world.split("train"), tok, "no_language")
    assert (blank.attention_mask.sum(axis=1) == 2).all()
    assert (blank.input_ids[:, 0] == tok.cls_id).all() and (blank.input_ids[:, 1] == tok.sep_id).all()
    rec = teacher_forced(tables, blank, [0, 1], max_steps=10, blind=True)
    assert not rec.views.any() and not rec.cand_feats.any() and not rec.action_inputs[..., :-5].any()
    assert rec.cand_angles.any()
    with pytest.raises(ValueError):
        InstructionDataset.build(world.split("train"), tok, "no_such")


def test_epoch_batches_cover_each_epoch_once() -> None:
    rows = np.concatenate([epoch_batches(10, 4, u, seed=3) for u in range(5)])
    assert sorted(rows[:10]) == list(range(10)) and sorted(rows[10:20]) == list(range(10))
    np.testing.assert_array_equal(epoch_batches(10, 4, 2, seed=3), rows[8:12])


def test_padded_candidate_is_rejected(tables: WorldTables) -> None:
    env = NavEnv(tables, max_steps=5)
    scan, vp = tables.keys[0]
    env.reset([EpisodeStart("x", scan, vp, 0.0, vp)])
    with pytest.raises(ValueError):
        env.step(np.array([tables.max_candidates]))

