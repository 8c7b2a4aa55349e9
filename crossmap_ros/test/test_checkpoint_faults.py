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


def test_weights_changed_after_saving_are_refused(ckpt: Path) -> None:
    """The digest in config.json ties the weights file to the checkpoint it was saved with."""
    from safetensors.torch import load_file, save_file

    weights = load_file(str(ckpt / "model.safetensors"))
    name = next(iter(weights))
    weights[name] = weights[name] + 1.0  # a valid file, other numbers
    save_file(weights, str(ckpt / "model.safetensors"))
    with pytest.raises(CheckpointError, match=r"model\.safetensors: sha256 differs from the weights_sha256"):
        load_model(ckpt)


def test_non_finite_weights_are_refused(tmp_path: Path) -> None:
    model = CrossMapTransformer(tiny_config())
    with torch.no_grad():
        model.stop.fill_(float("nan"))
    ckpt = save_checkpoint(tmp_path / "nan", model)  # digest and all: only the numbers are wrong
    with pytest.raises(CheckpointError, match=r"model\.safetensors: tensor 'stop' holds NaN or inf"):
        load_policy(ckpt)


@pytest.mark.parametrize(("hidden", "message"), [
    (10**9, r"config\.json: bad config: cannot build the model"),  # too big even to describe
    (4096, r"config does not match weights: tensor '.*' has shape"),  # big, and not these weights
])
def test_an_absurd_config_is_refused_before_anything_is_built(ckpt: Path, tmp_path: Path, hidden: int, message: str,
                                                               capsys: pytest.CaptureFixture[str]) -> None:
    import json
    import time

    from train_worlds import make_grid_world

    from crossmap_ros.cli import main

    meta = json.loads((ckpt / "config.json").read_text())
    meta["config"]["hidden"] = meta["config"]["ff_dim"] = hidden
    (ckpt / "config.json").write_text(json.dumps(meta))
    start = time.monotonic()
    with pytest.raises(CheckpointError, match=message):
        load_model(ckpt)
    assert time.monotonic() - start < 5.0  # checked on the meta device: nothing was allocated
    world = make_grid_world(tmp_path / "world")
    code = main(["eval", "--checkpoint", str(ckpt), "--world", str(world), "--split", "val_unseen",
                 "--out", str(tmp_path / "out.json")])
    err = capsys.readouterr().err
    assert code == 2 and str(ckpt) in err and "Traceback" not in err, err


def test_a_raw_actions_speaker_still_reads_the_checkpoint_it_is_given(tmp_path: Path) -> None:
    """`crossmap describe --checkpoint X` with a speaker that never reads o_a must still check X."""
    from test_model_cmt import F_DIM

    from crossmap_ros.model.describe import PathDescriber
    from crossmap_ros.model.speaker import CrossMapSpeaker
    from crossmap_ros.train.speaker.training import speaker_config

    speaker = save_checkpoint(tmp_path / "raw", CrossMapSpeaker(speaker_config("tiny", action_dim=F_DIM + 5,
                                                                               max_actions=8)),
                              trainer_state={"features": "raw_actions"})
    empty = tmp_path / "empty_cmt"
    empty.mkdir()
    for name in ("config.json", "model.safetensors"):
        (empty / name).write_bytes(b"")
    with pytest.raises(CheckpointError, match=r"empty_cmt/config\.json: not valid JSON"):
        PathDescriber.from_checkpoints(empty, speaker)
    good = save_checkpoint(tmp_path / "cmt", CrossMapTransformer(tiny_config()))
    assert PathDescriber.from_checkpoints(good, speaker).cmt is None  # read, checked, not used
