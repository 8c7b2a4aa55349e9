"""Checkpoints: safetensors round-trip with identical outputs, optimizer resume, clear errors."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch
from test_model_cmt import random_batch, tiny_config

from crossmap_ros.model.checkpoint import (
    CheckpointError,
    load_model,
    load_optimizer_state,
    load_trainer_state,
    read_config,
    save_checkpoint,
)
from crossmap_ros.model.cmt import CrossMapTransformer

torch.set_num_threads(1)


def _trained(tmp_path: Path) -> tuple[CrossMapTransformer, torch.optim.Optimizer, Path]:
    model = CrossMapTransformer(tiny_config())
    opt = torch.optim.Adam(model.parameters(), lr=1e-3)
    batch, targets = random_batch()
    for _ in range(2):
        opt.zero_grad()
        torch.nn.functional.cross_entropy(
            model(batch).logits.flatten(0, 1), targets.flatten()
        ).backward()
        opt.step()
    out = save_checkpoint(tmp_path / "ckpt", model, opt, {"epoch": 3, "step": 2})
    return model, opt, out


def test_round_trip_identical_outputs(tmp_path: Path) -> None:
    model, opt, path = _trained(tmp_path)
    assert sorted(p.name for p in path.iterdir()) == [
        "config.json", "model.safetensors", "optimizer.json", "optimizer.safetensors",
        "trainer_state.json",
    ]
    meta = json.loads((path / "config.json").read_text())
    assert meta["model_kind"] == "cmt" and meta["view_dim"] == 12 and "torch" in meta["versions"]
    loaded = load_model(path)
    assert not loaded.training
    batch, _ = random_batch(seed=9)
    assert torch.equal(loaded(batch).logits, model.eval()(batch).logits)

    opt2 = torch.optim.Adam(loaded.parameters(), lr=1e-3)
    load_optimizer_state(path, opt2)
    s1, s2 = opt.state_dict(), opt2.state_dict()
    assert s1["param_groups"] == s2["param_groups"]
    for pid, entries in s1["state"].items():
        for name, value in entries.items():
            assert torch.equal(value, s2["state"][pid][name])
    assert load_trainer_state(path) == {"epoch": 3, "step": 2}


def test_missing_directory_and_file(tmp_path: Path) -> None:
    with pytest.raises(CheckpointError, match="directory not found"):
        load_model(tmp_path / "nope")
    _, _, path = _trained(tmp_path)
    (path / "model.safetensors").unlink()
    with pytest.raises(CheckpointError, match="file missing.*model.safetensors"):
        load_model(path)


def test_config_weight_mismatch_names_tensor(tmp_path: Path) -> None:
    _, _, path = _trained(tmp_path)
    meta = json.loads((path / "config.json").read_text())
    meta["config"]["ff_dim"] = 96
    (path / "config.json").write_text(json.dumps(meta))
    with pytest.raises(CheckpointError, match=r"lang_layers\.0\.ff\.fc\.weight.*\(64, 32\).*\(96, 32\)"):
        load_model(path)


def test_unknown_kind_and_bad_config(tmp_path: Path) -> None:
    _, _, path = _trained(tmp_path)
    meta = json.loads((path / "config.json").read_text())
    (path / "config.json").write_text(json.dumps({**meta, "model_kind": "rnn"}))
    with pytest.raises(CheckpointError, match="unknown model kind 'rnn'"):
        read_config(path)
    meta["config"]["bogus"] = 1
    (path / "config.json").write_text(json.dumps(meta))
    with pytest.raises(CheckpointError, match="unknown field.*bogus"):
        read_config(path)


def test_seq2seq_and_speaker_round_trip(tmp_path: Path) -> None:
    from test_model_seq2seq import tiny as tiny_seq2seq
    from test_model_speaker import tiny as tiny_speaker

    agent = tiny_seq2seq().eval()
    batch, _ = random_batch()
    loaded = load_model(save_checkpoint(tmp_path / "s2s", agent))
    assert torch.equal(loaded(batch).logits, agent(batch).logits)

    speaker = tiny_speaker().eval()
    path = save_checkpoint(tmp_path / "cms", speaker)
    assert read_config(path)[0] == "speaker"
    o_a, pm = torch.randn(2, 4, 16), torch.ones(2, 4, dtype=torch.bool)
    assert torch.equal(load_model(path).decode(o_a, pm, 2, 8), speaker.decode(o_a, pm, 2, 8))
