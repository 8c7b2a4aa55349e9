"""NavigationPolicy: checkpoint -> reset -> KV-cached steps equal the teacher-forced model."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import torch
from test_model_cmt import F_DIM, tiny_config

from crossmap_ros.model.checkpoint import save_checkpoint
from crossmap_ros.model.cmt import CrossMapTransformer, NavBatch
from crossmap_ros.model.inference import CandidateEdge, NavigationPolicy
from crossmap_ros.world.geometry import candidate_angle_features, view_angle_features, view_index

torch.set_num_threads(1)
INSTRUCTION = "Walk out of the bathroom and wait on the stairs on the right."


@pytest.fixture(scope="module")
def policy(tmp_path_factory: pytest.TempPathFactory) -> NavigationPolicy:
    torch.manual_seed(0)
    model = CrossMapTransformer(tiny_config(vocab_size=30522, word_dim=16, max_actions=4))
    torch.nn.init.normal_(model.stop, std=0.001)  # make an early STOP unlikely
    path = save_checkpoint(Path(tmp_path_factory.mktemp("ckpt")), model)
    # fp32: the tests compare with the fp32 teacher-forced model; `auto` would pick bf16 wherever a
    # bf16 step happens to time faster (a loaded bf16 CPU does), and the comparison would not fit
    return NavigationPolicy.from_checkpoint(path, precision="fp32")


def _edges(rng: np.random.Generator, n: int, step: int) -> list[CandidateEdge]:
    return [
        CandidateEdge(f"n{step}_{j}", float(rng.uniform(0, 2 * math.pi)),
                      float(rng.uniform(-0.4, 0.4)), float(rng.uniform(0.5, 3)))
        for j in range(n)
    ]


def test_policy_matches_teacher_forced_forward(policy: NavigationPolicy) -> None:
    info = policy.reset(INSTRUCTION)
    assert not info.truncated and info.num_tokens > 3
    rng = np.random.default_rng(0)
    heading, rec = 0.3, []
    for step in range(4):
        pano = rng.standard_normal((36, F_DIM)).astype(np.float32)
        edges = _edges(rng, 3, step)
        d = policy.step(pano, heading, edges)
        assert set(d.probabilities) == {"STOP", *(e.target_id for e in edges)}
        assert math.isclose(sum(d.probabilities.values()), 1.0, rel_tol=1e-5)
        rec.append((pano, heading, edges, d))
        if d.stop:
            break
        assert d.target_id == edges[d.index - 1].target_id
        heading = d.heading
    # rebuild the same episode as a NavBatch (the trainer's format) and compare
    t, c = len(rec), 3
    views = torch.zeros(1, t, 36, F_DIM)
    vang = torch.zeros(1, t, 36, 4)
    cf = torch.zeros(1, t, c, F_DIM)
    ca = torch.zeros(1, t, c, 5)
    acts = torch.zeros(1, t, F_DIM + 5)
    for i, (pano, h, edges, d) in enumerate(rec):
        views[0, i] = torch.from_numpy(pano)
        vang[0, i] = torch.from_numpy(view_angle_features(h))
        cf[0, i] = torch.from_numpy(pano[[view_index(e.heading, e.elevation) for e in edges]])
        ca[0, i] = torch.from_numpy(candidate_angle_features(
            h, [e.heading for e in edges], [e.elevation for e in edges],
            [e.distance for e in edges]))
        if i + 1 < t:
            acts[0, i + 1] = torch.cat([cf[0, i, d.index - 1], ca[0, i, d.index - 1]])
    enc = policy.tokenizer.encode(INSTRUCTION)
    batch = NavBatch(enc.input_ids, enc.attention_mask, views, vang, cf, ca,
                     torch.ones(1, t, c, dtype=torch.bool), acts, torch.ones(1, t, dtype=torch.bool))
    with torch.no_grad():
        probs = policy.model(batch).logits[0].softmax(-1)
    for i, (_, _, edges, d) in enumerate(rec):
        got = [d.probabilities.get("STOP")] + [d.probabilities.get(e.target_id) for e in edges]
        np.testing.assert_allclose(got, probs[i].numpy(), atol=1e-5)
    assert len(rec) == 4 and not rec[-1][3].stop  # max_actions=4 reached: next is a forced STOP
    forced = policy.step(rec[0][0], 0.0, rec[0][2])
    assert forced.stop and forced.forced
    with pytest.raises(RuntimeError, match="reset"):
        policy.step(rec[0][0], 0.0, rec[0][2])


def test_policy_validates_inputs(policy: NavigationPolicy) -> None:
    with pytest.raises(ValueError, match="empty"):
        policy.reset("   ")
    info = policy.reset(" ".join(["go straight past the kitchen table"] * 8))
    assert info.truncated and info.num_tokens == 42
    pano = np.zeros((36, F_DIM), dtype=np.float32)
    with pytest.raises(ValueError, match=r"shape \(36, 12\), got \(35, 12\)"):
        policy.step(pano[:35], 0.0, [])
    bad = pano.copy()
    bad[3, 4] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        policy.step(bad, 0.0, [])
    with pytest.raises(ValueError, match="unique"):
        policy.step(pano, 0.0, [CandidateEdge("a", 0, 0, 1), CandidateEdge("a", 1, 0, 1)])
    d = policy.step(pano, 0.0, [])  # no edges: only STOP is possible
    assert d.stop and d.target_id is None and d.probabilities == {"STOP": 1.0}


def test_bf16_policy_keeps_the_fp32_probabilities(tmp_path: Path) -> None:
    """The robot's bf16 policy (weights converted, not autocast) gives the fp32 distribution."""
    torch.manual_seed(1)
    model = CrossMapTransformer(tiny_config(vocab_size=30522, word_dim=16, max_actions=4))
    path = save_checkpoint(tmp_path, model)
    exact = NavigationPolicy.from_checkpoint(path, precision="fp32")
    low = NavigationPolicy.from_checkpoint(path, precision="bf16")
    assert next(low.model.parameters()).dtype == torch.bfloat16
    rng = np.random.default_rng(1)
    exact.reset(INSTRUCTION)
    low.reset(INSTRUCTION)
    for step in range(3):
        pano = rng.standard_normal((36, F_DIM)).astype(np.float32)
        edges = _edges(rng, 3, step)
        a, b = exact.step(pano, 0.3, edges), low.step(pano, 0.3, edges)
        for key, p in a.probabilities.items():
            assert abs(p - b.probabilities[key]) < 0.05
        if a.stop or b.stop:
            break


def test_fp16_policy_on_cpu_is_refused(tmp_path: Path) -> None:
    path = save_checkpoint(tmp_path, CrossMapTransformer(tiny_config(vocab_size=30522, word_dim=16)))
    with pytest.raises(ValueError, match="fp16 needs a CUDA device"):
        NavigationPolicy.from_checkpoint(path, precision="fp16")
