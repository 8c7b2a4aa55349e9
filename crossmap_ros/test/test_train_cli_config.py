"""`crossmap train` flags: periods are validated before the run (issue 16: `--eval-every 0` was a
ZeroDivisionError), `--max-tokens` reaches the model and the tokenizer (issue 13), and `--out` is
checked before any work."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch
from train_worlds import make_grid_world

from crossmap_ros.cli import main
from crossmap_ros.model.config import CMTConfig
from crossmap_ros.train.config import model_config, preset


def _never(*args: object, **kwargs: object) -> None:
    raise AssertionError("training started before the flags and --out were checked")


@pytest.mark.parametrize(("flag", "name"), [("--eval-every", "eval_every"), ("--checkpoint-every", "checkpoint_every"),
                                            ("--batch-size", "batch_size"), ("--updates", "updates")])
def test_zero_periods_are_refused_before_training(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                  capsys: pytest.CaptureFixture[str], flag: str, name: str) -> None:
    monkeypatch.setattr("crossmap_ros.train.trainer.train", _never)
    assert main(["train", "--world", str(tmp_path), "--out", str(tmp_path / "run"), "--config", "tiny", flag, "0"]) == 2
    assert f"{name} must be > 0, got 0" in capsys.readouterr().err


def test_blocked_out_is_refused_before_training(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.setattr("crossmap_ros.train.trainer.train", _never)
    (tmp_path / "file").write_text("x")
    assert main(["train", "--world", str(tmp_path), "--out", str(tmp_path / "file" / "run"), "--config", "tiny"]) == 2
    assert "is a file, not a folder" in capsys.readouterr().err


def test_max_tokens_reaches_model_and_tokenizer(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from crossmap_ros.train import trainer
    from crossmap_ros.train.distributed import DistInfo

    seen = {}

    def record(config: object, options: object) -> dict:
        seen.update(config=config, options=options)
        return {"splits": {}}

    monkeypatch.setattr(trainer, "train", record)
    world = make_grid_world(tmp_path / "w")
    assert main(["train", "--world", str(world), "--out", str(tmp_path / "run"), "--config", "tiny",
                 "--max-tokens", "64"]) == 0
    config = seen["config"]
    assert config.model_overrides == {"max_tokens": 64}
    assert model_config("cmt", config, 8).max_tokens == 64 == model_config("seq2seq", config, 8).max_tokens
    assert model_config("cmt", preset("paper"), 8).max_tokens == 42  # the paper preset keeps 42
    run = trainer.Trainer(config, seen["options"], torch.device("cpu"), DistInfo())
    assert run.data["train"].input_ids.shape[1] == 64
    assert run.model.config.max_tokens == 64


def test_max_tokens_limits_and_resume(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(ValueError, match=r"max_tokens must be in \[3, 512\]"):
        CMTConfig(view_dim=8, max_tokens=513)
    assert CMTConfig(view_dim=8, max_tokens=600, pretrained_words=False).max_tokens == 600
    out = tmp_path / "run"
    out.mkdir()
    config = preset("tiny")
    (out / "run.json").write_text(json.dumps({"train_config": config.to_dict(), "model": "cmt", "ablation": "none"}))
    assert main(["train", "--world", str(tmp_path), "--out", str(out), "--resume", "--max-tokens", "64"]) == 2
    assert "was started with 42" in capsys.readouterr().err


def test_model_set_reaches_the_model_config(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    """`--model-set FIELD=VALUE` (issue 13's ablations: dropout, env_dropout) sets model config fields,
    refuses unknown ones by name, and cannot change a resumed run."""
    from crossmap_ros.train import trainer

    seen = {}
    monkeypatch.setattr(trainer, "train", lambda config, options: seen.update(config=config) or {"splits": {}})
    world = make_grid_world(tmp_path / "w")
    assert main(["train", "--world", str(world), "--out", str(tmp_path / "run"), "--config", "tiny",
                 "--model-set", "dropout=0.3", "--model-set", "env_dropout=0.2"]) == 0
    config = seen["config"]
    assert config.model_overrides == {"dropout": 0.3, "env_dropout": 0.2}
    assert (model_config("cmt", config, 8).dropout, model_config("cmt", config, 8).env_dropout) == (0.3, 0.2)
    assert main(["train", "--world", str(world), "--out", str(tmp_path / "r2"), "--config", "tiny",
                 "--model-set", "dropuot=0.3"]) == 2
    assert "cmt configs have no field 'dropuot'" in capsys.readouterr().err
    out = tmp_path / "resumed"
    out.mkdir()
    (out / "run.json").write_text(json.dumps({"train_config": {**preset("tiny").to_dict(),
                                                               "model_overrides": {"dropout": 0.3}},
                                              "model": "cmt", "ablation": "none"}))
    assert main(["train", "--world", str(world), "--out", str(out), "--resume", "--model-set", "dropout=0.5"]) == 2
    assert "was started with 0.3" in capsys.readouterr().err
