"""Damaged checkpoints (issue 16, item 4): every loader names the file and the problem.

We run as root, so an unreadable file is simulated: safetensors itself reports any failure to open
a file as "No such file or directory", which is what an operator saw for a 0600 checkpoint.
"""

from __future__ import annotations

from pathlib import Path

import pytest
import torch
from test_model_cmt import tiny_config

from crossmap_ros.model import checkpoint as checkpoint_module
from crossmap_ros.model.checkpoint import (
    CheckpointError,
    load_model,
    load_optimizer_state,
    load_trainer_state,
    read_config,
    save_checkpoint,
    weights_digest,
)
from crossmap_ros.model.cmt import CrossMapTransformer
from crossmap_ros.model.policy_loader import load_policy


@pytest.fixture()
def ckpt(tmp_path: Path) -> Path:
    model = CrossMapTransformer(tiny_config())
    opt = torch.optim.Adam(model.parameters())
    return save_checkpoint(tmp_path / "ckpt", model, opt, {"epoch": 1})


def _truncate(path: Path, keep: float = 0.5) -> None:
    data = path.read_bytes()
    path.write_bytes(data[: int(len(data) * keep)])


def test_truncated_weights_name_the_file(ckpt: Path) -> None:
    _truncate(ckpt / "model.safetensors")
    with pytest.raises(CheckpointError, match=r"model\.safetensors: not a valid safetensors file \(truncated"):
        load_model(ckpt)
    with pytest.raises(CheckpointError, match=r"model\.safetensors: not a valid safetensors"):
        load_policy(ckpt)


def test_truncated_header_and_optimizer(ckpt: Path) -> None:
    _truncate(ckpt / "optimizer.safetensors", keep=0.0001)
    opt = torch.optim.Adam(load_model(ckpt).parameters())
    with pytest.raises(CheckpointError, match=r"optimizer\.safetensors: not a valid safetensors"):
        load_optimizer_state(ckpt, opt)


@pytest.mark.parametrize("name", ["config.json", "optimizer.json", "trainer_state.json"])
def test_truncated_json_names_the_file(ckpt: Path, name: str) -> None:
    _truncate(ckpt / name)
    with pytest.raises(CheckpointError, match=rf"{name}: not valid JSON \(truncated"):
        if name == "config.json":
            read_config(ckpt)
        elif name == "optimizer.json":
            load_optimizer_state(ckpt, torch.optim.Adam(CrossMapTransformer(tiny_config()).parameters()))
        else:
            load_trainer_state(ckpt)


def test_folder_where_the_weights_should_be(ckpt: Path) -> None:
    (ckpt / "model.safetensors").unlink()
    (ckpt / "model.safetensors").mkdir()
    with pytest.raises(CheckpointError, match=r"model\.safetensors: not a regular file"):
        load_model(ckpt)
    with pytest.raises(CheckpointError, match="not a regular file"):
        weights_digest(ckpt)


def test_unreadable_weights_say_permission_denied(ckpt: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    target = ckpt / "model.safetensors"
    real_open = Path.open

    def deny(self: Path, *args, **kwargs):  # noqa: ANN002, ANN003, ANN202 - Path.open's signature
        if self == target:
            raise PermissionError(13, "Permission denied", str(self))
        return real_open(self, *args, **kwargs)

    def safetensors_open(path: str, device: str = "cpu") -> None:
        if Path(path) == target:  # what safetensors raises for any file it cannot open
            raise FileNotFoundError(f"No such file or directory: {path!r}")
        raise AssertionError("unexpected file")

    monkeypatch.setattr(Path, "open", deny)
    monkeypatch.setattr(checkpoint_module, "load_file", safetensors_open)
    with pytest.raises(CheckpointError, match=r"model\.safetensors: unreadable \(permission denied\)") as info:
        load_model(ckpt)
    assert "No such file" not in str(info.value)


def test_eval_cli_reports_the_damaged_file(ckpt: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from train_worlds import make_grid_world

    from crossmap_ros.cli import main

    world = make_grid_world(tmp_path / "world")
    _truncate(ckpt / "model.safetensors")
    code = main(["eval", "--checkpoint", str(ckpt), "--world", str(world), "--split", "val_unseen",
                 "--out", str(tmp_path / "out.json")])
    err = capsys.readouterr().err
    assert code == 2 and "model.safetensors: not a valid safetensors file" in err and str(ckpt) in err
