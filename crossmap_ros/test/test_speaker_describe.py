"""PathDescriber and `crossmap describe`: instructions for valid paths, clear errors for bad ones."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch
from train_worlds import make_grid_world

from crossmap_ros.cli import main
from crossmap_ros.model.describe import PathDescriber
from crossmap_ros.train.dbt.run import DBTRun
from crossmap_ros.train.dbt.config import dbt_preset
from crossmap_ros.world.world import World

torch.set_num_threads(1)


@pytest.fixture(scope="module")
def trained(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    world = make_grid_world(tmp_path_factory.mktemp("grid"))
    out = tmp_path_factory.mktemp("dbt")
    DBTRun(dbt_preset("tiny", epochs=1), world, out, progress=False).run()
    return world, out / "cmt"


def test_describer_writes_an_instruction_for_a_valid_path(trained) -> None:
    world_dir, cmt = trained
    world = World.load(world_dir)
    describer = PathDescriber.from_checkpoints(cmt, device="cpu")
    assert describer.cmt is not None  # the CMS reads the CMT's o_a
    for beam in (1, 3):
        text = describer.describe(world, "g2", ["g2_00", "g2_01", "g2_11"], beam_size=beam)
        assert isinstance(text, str) and text.strip()
    # A one-node path has no move: refused, where the speaker used to invent a route for it.
    with pytest.raises(ValueError, match=r"the path is one node \('g2_00'\): it has no move to describe"):
        describer.describe(world, "g2", ["g2_00"])


def test_batched_description_equals_one_path_at_a_time(trained) -> None:
    """Padding shorter paths to the longest must not change what the speaker says about them."""
    from crossmap_ros.model.describe import path_action_tokens

    world_dir, cmt = trained
    world = World.load(world_dir)
    describer = PathDescriber.from_checkpoints(cmt)
    paths = [["g2_00"], ["g2_00", "g2_01", "g2_11", "g2_12"], ["g2_00", "g2_10"]]
    tokens = [path_action_tokens(world.graphs["g2"], world.features, p) for p in paths]
    for beam in (1, 2):
        assert describer.describe_token_batch(tokens, beam) == [describer.describe_tokens(t, beam) for t in tokens]


def test_describer_rejects_unknown_nodes_and_non_edges(trained) -> None:
    world_dir, cmt = trained
    world = World.load(world_dir)
    describer = PathDescriber.from_checkpoints(cmt, cmt / "speaker")
    with pytest.raises(ValueError, match=r"unknown node id 'g2_99' in scan g2"):
        describer.describe(world, "g2", ["g2_00", "g2_99"])
    with pytest.raises(ValueError, match=r"step 1: g2_01 -> g2_22 is not an edge of scan g2"):
        describer.describe(world, "g2", ["g2_00", "g2_01", "g2_22"])
    with pytest.raises(ValueError, match="unknown scan 'nope'"):
        describer.describe(world, "nope", ["g2_00"])
    with pytest.raises(ValueError, match="empty"):
        describer.describe(world, "g2", [])


def test_cli_describe(trained, capsys: pytest.CaptureFixture[str]) -> None:
    world_dir, cmt = trained
    base = ["describe", "--checkpoint", str(cmt), "--world", str(world_dir), "--beam", "2"]
    assert main([*base, "--path", "g3_00,g3_10,g3_20"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["scan"] == "g3" and out["instruction"].strip() and out["human"] == []
    assert main([*base, "--path-id", str(World.load(world_dir).split("val_unseen")[0].path_id)]) == 0
    assert json.loads(capsys.readouterr().out)["human"]
    assert main([*base, "--path", "g3_00,g3_22"]) == 2
    assert "step 0: g3_00 -> g3_22 is not an edge" in capsys.readouterr().err
    assert main([*base, "--path", "zz_00,g3_10"]) == 2
    assert "unknown node id 'zz_00'" in capsys.readouterr().err
    assert main([*base, "--path", "g3_10"]) == 2
    assert "the path is one node ('g3_10'): it has no move to describe" in capsys.readouterr().err


def test_cli_describe_all_writes_a_followable_r2r_split(trained, tmp_path: Path,
                                                         capsys: pytest.CaptureFixture[str]) -> None:
    """--all labels every path; the file is a split a navigator can be evaluated on."""
    import shutil

    world_dir, cmt = trained
    copy = shutil.copytree(world_dir, tmp_path / "world")
    out = copy / "r2r" / "R2R_val_unseen_speaker.json"
    assert main(["describe", "--checkpoint", str(cmt), "--world", str(copy), "--split", "val_unseen",
                 "--all", "--out", str(out), "--beam", "1"]) == 0
    human, spoken = World.load(copy).split("val_unseen"), World.load(copy).split("val_unseen_speaker")
    assert [(e.path_id, e.path) for e in spoken] == [(e.path_id, e.path) for e in human]
    assert all(len(e.instructions) == 1 and e.instructions[0].strip() for e in spoken)
    capsys.readouterr()
    assert main(["eval", "--checkpoint", str(cmt), "--world", str(copy), "--split", "val_unseen_speaker",
                 "--out", str(tmp_path / "trajectories.json")]) == 0
    assert "SR" in json.loads(capsys.readouterr().out)
    assert main(["describe", "--checkpoint", str(cmt), "--world", str(copy), "--all"]) == 2
    assert "--all and --out go together" in capsys.readouterr().err
