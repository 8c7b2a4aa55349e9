"""One model registry (issue 15, item 5): a registered kind is built, saved, loaded and checked
against the NavigationModel protocol from its registry line alone."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
import torch
from test_model_speaker import tiny as tiny_speaker

from crossmap_ros.model.checkpoint import CheckpointError, load_model, model_kind, save_checkpoint
from crossmap_ros.model.interface import NavigationModel
from crossmap_ros.model.policy_loader import load_policy
from crossmap_ros.model.registry import MODEL_KINDS, NAVIGATION_KINDS
from crossmap_ros.train import config as train_config
from crossmap_ros.train.config import TrainConfig, build_model, model_config


@pytest.mark.parametrize("kind", NAVIGATION_KINDS)
def test_every_navigation_kind_builds_saves_loads_and_navigates(tmp_path: Path, kind: str) -> None:
    model = build_model(kind, model_config(kind, TrainConfig(model_size="tiny"), 8))
    assert isinstance(model, NavigationModel) and isinstance(model, MODEL_KINDS[kind].model_class)
    assert model_kind(model) == kind
    assert type(model).supports_path_masking == (kind == "cmt")  # a class attribute: no instance needed
    loaded = load_policy(save_checkpoint(tmp_path / kind, model)).model
    assert isinstance(loaded, NavigationModel) and type(loaded) is type(model)
    for name, tensor in model.state_dict().items():
        assert torch.equal(loaded.state_dict()[name], tensor)


def test_the_trainer_offers_exactly_the_navigation_kinds() -> None:
    assert train_config.MODEL_KINDS == NAVIGATION_KINDS == ("cmt", "seq2seq")
    assert set(MODEL_KINDS) == {"cmt", "seq2seq", "speaker"}


def test_a_speaker_is_no_navigation_policy(tmp_path: Path) -> None:
    speaker = tiny_speaker()
    assert not MODEL_KINDS["speaker"].navigates and not isinstance(speaker, NavigationModel)
    path = save_checkpoint(tmp_path / "speaker", speaker)
    assert type(load_model(path)) is type(speaker)
    with pytest.raises(CheckpointError, match="a speaker checkpoint is not a navigation policy"):
        load_policy(path)


def test_the_registry_is_torch_free_at_import() -> None:
    """train/config.py reads it for the CLI parsers, which must not load torch."""
    code = ("import sys; import crossmap_ros.model.registry, crossmap_ros.train.config; "
            "assert 'torch' not in sys.modules, 'torch imported'")
    subprocess.run([sys.executable, "-c", code], check=True)
