"""DBT end to end on a tiny world: the lambda gates, the success mask in the loop, exact resume, CLI."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest
import torch
from safetensors.torch import load_file
from train_worlds import make_grid_world

from crossmap_ros.cli import main
from crossmap_ros.model.checkpoint import weights_digest
from crossmap_ros.model.describe import PathDescriber
from crossmap_ros.train.dbt import run as dbt_module
from crossmap_ros.train.dbt.run import DBTRun
from crossmap_ros.train.dbt.config import dbt_preset
from crossmap_ros.world.r2r import load_r2r, save_r2r

torch.set_num_threads(1)


@pytest.fixture(scope="module")
def world_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The grid world plus unlabeled augmentation paths (the train paths without instructions)."""
    root = make_grid_world(tmp_path_factory.mktemp("grid"))
    train = load_r2r(root / "r2r" / "R2R_train.json")
    for ep in train:
        ep.path_id, ep.instructions = f"a{ep.path_id}", []
    save_r2r(root / "r2r" / "R2R_aug.json", train)
    return root


def _rows(path: Path) -> list[dict[str, str]]:
    with path.open() as f:
        return list(csv.DictReader(f))


def _run(world: Path, out: Path, **overrides) -> DBTRun:
    run = DBTRun(dbt_preset("tiny", **overrides), world, out, progress=False)
    run.run()
    return run


@pytest.fixture(scope="module")
def lam0(world_dir: Path, tmp_path_factory: pytest.TempPathFactory) -> DBTRun:
    """One uninterrupted run with lambda 0 (every generated instruction passes)."""
    return _run(world_dir, tmp_path_factory.mktemp("lam0") / "r", lam=0.0)


def test_lambda_zero_admits_generated_data_and_augmentation(lam0: DBTRun) -> None:
    out = lam0.folder.out
    epochs = _rows(out / "epochs.csv")
    assert [r["epoch"] for r in epochs] == ["0", "1", "2"]
    assert all(r["aug_enabled_next"] == "1" for r in epochs)  # val SPICE >= 0 always passes
    assert [int(r["aug_labeled"]) for r in epochs[1:]] == [6, 6]
    assert all(int(r["gt_passed"]) == int(r["gt_generated"]) == 6 for r in epochs[1:])
    finetune = [r for r in _rows(out / "train.csv") if r["phase"] == "finetune"]
    # each epoch: 6 GT + 6 aug pairs over 3 updates = 4 per update, capped at half the batch (3)
    assert [int(r["synthetic_rows"]) for r in finetune] == [3] * 6
    results = json.loads((out / "results.json").read_text())
    assert set(results["speaker"]) == {"val_seen", "val_unseen"}
    assert "SPICE_approx_100" in results["speaker"]["val_unseen"]
    state = json.loads((out / "cmt" / "speaker" / "trainer_state.json").read_text())
    assert state["cmt_sha256"] == weights_digest(out / "cmt")  # `crossmap describe` checks it
    assert PathDescriber.from_checkpoints(out / "cmt").cmt is not None


def test_unreachable_lambda_rejects_everything_and_never_augments(world_dir: Path, tmp_path: Path) -> None:
    _run(world_dir, tmp_path / "r", lam=101.0)
    epochs = _rows(tmp_path / "r" / "epochs.csv")
    assert all(r["aug_enabled_next"] == "0" for r in epochs)
    assert all(int(r["aug_labeled"]) == 0 and int(r["gt_passed"]) == 0 for r in epochs[1:])
    finetune = [r for r in _rows(tmp_path / "r" / "train.csv") if r["phase"] == "finetune"]
    assert all(int(r["synthetic_rows"]) == 0 for r in finetune)


def test_speaker_learns_only_from_successful_rollouts(world_dir: Path, tmp_path: Path,
                                                      monkeypatch: pytest.MonkeyPatch) -> None:
    seen: list[tuple[int, int]] = []
    real_mask = dbt_module.success_mask

    def every_other_fails(*args, **kwargs) -> np.ndarray:
        ok = real_mask(*args, **kwargs)
        ok[::2] = False  # declare half of the rollouts failed, whatever they did
        return ok

    monkeypatch.setattr(dbt_module, "success_mask", every_other_fails)
    run = DBTRun(dbt_preset("tiny", lam=101.0), world_dir, tmp_path / "r", progress=False)
    real_update = run._speaker_on

    def spy(batch) -> float:
        seen.append((run.state.update, batch.features.shape[0]))
        return real_update(batch)

    run._speaker_on = spy
    run.run()
    c = run.config
    finetune = [r for r in _rows(tmp_path / "r" / "train.csv") if r["phase"] == "finetune"]
    by_update = {u + 1: n for u, n in seen if u >= c.pretrain_updates}
    assert len(finetune) == c.epochs * c.epoch_updates
    for r in finetune:
        success = int(r["rollout_success"])
        assert success <= c.batch_size // 2  # the even rows never count
        assert by_update.get(int(r["update"]), 0) == success
    assert sum(n for u, n in seen if u < c.pretrain_updates) == c.pretrain_updates * c.batch_size

    monkeypatch.setattr(dbt_module, "success_mask", lambda *a, **k: np.zeros(len(a[1]), dtype=bool))
    run = DBTRun(dbt_preset("tiny", lam=101.0, epochs=1), world_dir, tmp_path / "none", progress=False)
    run.run()
    assert run.state.speaker_steps == c.pretrain_updates  # no success: no CMS update after pre-training


def test_resume_continues_exactly(world_dir: Path, tmp_path: Path, lam0: DBTRun) -> None:
    whole = lam0
    for stop_at in (2, 6):  # in pre-training, then inside DBT epoch 1 (pools in the state)
        run = DBTRun(dbt_preset("tiny", lam=0.0), world_dir, tmp_path / "split", progress=False,
                     resume=True)
        run._out_of_time = lambda start, run=run, stop_at=stop_at: run.state.update >= stop_at
        assert run.run() == {}
        assert run.state.update == stop_at
    resumed = DBTRun(dbt_preset("tiny", lam=0.0), world_dir, tmp_path / "split", progress=False,
                          resume=True)
    resumed.run()
    assert resumed.state.update == whole.state.update
    for part in ("cmt", "cmt/speaker"):
        a = load_file(str(whole.folder.out / part / "model.safetensors"))
        b = load_file(str(tmp_path / "split" / part / "model.safetensors"))
        for name in a:
            torch.testing.assert_close(a[name], b[name], msg=f"{part}: {name}")
    assert _rows(whole.folder.out / "train.csv")[-1]["cmt_loss"] == _rows(tmp_path / "split" / "train.csv")[-1]["cmt_loss"]
    assert len(_rows(tmp_path / "split" / "epochs.csv")) == 3


@pytest.mark.parametrize("variant", ["type1", "bt"])
def test_cli_runs_ablation_variants(world_dir: Path, tmp_path: Path, variant: str) -> None:
    out = tmp_path / variant
    assert main(["train", "--phase", "dbt", "--dbt-config", "tiny", "--variant", variant,
                 "--world", str(world_dir), "--out", str(out), "--no-progress"]) == 0
    results = json.loads((out / "results.json").read_text())
    assert results["variant"] == variant and results["updates"] == 10
    assert bool(results["speaker"]) == (variant == "bt")
    if variant == "bt":
        assert results["speaker_seconds"] > 0
        assert [int(r["aug_labeled"]) for r in _rows(out / "epochs.csv")[1:]] == [12, 12]


def test_synthetic_share_spreads_the_pool_over_the_epoch(world_dir: Path, tmp_path: Path) -> None:
    """Only the GT pairs (no augmentation: its gate is shut) -> 6 pairs / 3 updates = 2 per update."""
    run = DBTRun(dbt_preset("tiny", lam=0.0, epochs=1), world_dir, tmp_path / "r", progress=False)
    run._end_epoch_real = run._end_epoch

    def shut_gate(epoch: int) -> None:
        run._end_epoch_real(epoch)
        run.state.aug_enabled = False

    run._end_epoch = shut_gate
    run.run()
    finetune = [r for r in _rows(tmp_path / "r" / "train.csv") if r["phase"] == "finetune"]
    assert [int(r["synthetic_rows"]) for r in finetune] == [2, 2, 2]


def test_teacher_mix_one_makes_every_finetuning_rollout_reach_the_goal(world_dir: Path, tmp_path: Path) -> None:
    """DAgger in the DBT loop: at mix 1 each rollout walks the teacher's path (and STOPs at the goal)."""
    run = _run(world_dir, tmp_path / "mix1", lam=101.0, finetune_teacher_mix=1.0)
    finetune = [r for r in _rows(tmp_path / "mix1" / "train.csv") if r["phase"] == "finetune"]
    assert [int(r["rollout_success"]) for r in finetune] == [run.config.batch_size] * len(finetune)
    _run(world_dir, tmp_path / "mix0", lam=101.0, finetune_teacher_mix=0.0)
    untrained = [int(r["rollout_success"]) for r in _rows(tmp_path / "mix0" / "train.csv") if r["phase"] == "finetune"]
    assert sum(untrained) < run.config.batch_size * len(untrained)


def test_teacher_mix_out_of_range_is_rejected() -> None:
    with pytest.raises(ValueError, match="finetune_teacher_mix"):
        dbt_preset("tiny", finetune_teacher_mix=1.5)
