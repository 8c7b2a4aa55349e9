"""One config shape for every training phase: a shared Adam block and a strict run.json round-trip
that still reads the run.json files written before it (issue 15, item 4)."""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path

import pytest

from crossmap_ros.cli import main
from crossmap_ros.commands import train as train_command
from crossmap_ros.train.config import PRESETS, TrainConfig, preset
from crossmap_ros.train.dbt.config import DBT_PRESETS, DBTConfig, dbt_preset
from crossmap_ros.train.run_config import RunConfig
from crossmap_ros.train.speaker.config import SpeakerRunConfig

# The config entries of run.json as the code before RunConfig wrote them (`crossmap train --config
# paper`, `--phase dbt --dbt-config tiny`, `--phase speaker` with the defaults).
OLD_TRAIN = {"model_size": "paper", "model_overrides": {}, "batch_size": 50, "lr": 0.0005, "betas": [0.99, 0.9],
             "weight_decay": 0.0, "grad_clip": 5.0, "updates": 30000, "pretrain_updates": 10000,
             "finetune_teacher_weight": 0.0, "finetune_teacher_mix": 0.0, "mask_prob": 0.15, "mask_weight": 1.0,
             "max_steps": 15, "eval_every": 250, "eval_batch_size": 128, "eval_episodes": 0, "checkpoint_every": 100,
             "log_every": 10, "select_metric": "SR", "seed": 0, "precision": "bf16", "language_augment": 0.0}
OLD_DBT = {"variant": "dbt", "model_size": "tiny", "speaker_size": "tiny", "batch_size": 6, "speaker_batch_size": 6,
           "lr": 0.0005, "betas": [0.9, 0.999], "grad_clip": 5.0, "finetune_teacher_mix": 0.5,
           "finetune_teacher_weight": 1.0, "pretrain_updates": 4, "epochs": 2, "epoch_updates": 3, "mask_prob": 0.15,
           "lam": 0.0, "gt_paths_per_epoch": 6, "aug_paths_per_epoch": 6, "bt_speaker_updates": 0, "max_steps": 8,
           "eval_episodes": 8, "eval_paths": 4, "final_episodes": 8, "final_paths": 4, "success_radius": 3.0,
           "checkpoint_every": 2, "seed": 0}
OLD_SPEAKER = {"features": "cmt_o_a", "size": "small", "batch_size": 32, "lr": 0.0005, "betas": [0.9, 0.999],
               "grad_clip": 5.0, "updates": 2000, "eval_every": 250, "eval_paths": 100, "final_paths": 200,
               "max_steps": 15, "checkpoint_every": 100, "seed": 0, "precision": "bf16"}


def test_run_json_of_today_still_loads() -> None:
    # runs of then asked for bf16 explicitly and keep it on resume (today's default is auto)
    # and they chose best/ on val_unseen (nav) or on both val subsets (speaker), as before the fields
    assert TrainConfig.from_dict(OLD_TRAIN) == dataclasses.replace(preset("paper"), precision="bf16",
                                                                 select_split="val_unseen")
    assert TrainConfig.from_dict(OLD_TRAIN).betas == (0.99, 0.9)
    # weight_decay absent: the default 0; the recipe fields of issue 12 absent: the recipe it started with;
    # no precision field: the DBT loop of then ran fp32
    # no synthetic_* fields (issue 25): half the batch at most, greedy decodes without n-gram blocking;
    # no speaker_gt_paths: the CMS learned from its own successes alone; no aug_draw: a fresh sample each epoch
    assert DBTConfig.from_dict(OLD_DBT) == dbt_preset("tiny", mutual=False, speaker_rollouts="dagger",
                                                      speaker_min_ndtw=0.0, precision="fp32", synthetic_share=0.5,
                                                      synthetic_beam=1, synthetic_no_repeat_ngram=0,
                                                      speaker_gt_paths=False, aug_draw="sample")
    new = dbt_preset("tiny")
    assert new.mutual and new.speaker_rollouts == "own" and new.speaker_gt_paths  # new runs: the fixes
    assert (dbt_preset("tiny").synthetic_beam, dbt_preset("tiny").synthetic_no_repeat_ngram) == (3, 4)
    # a recorded sample size is kept; only new runs stream through the set, as many as the batches take (0)
    assert DBTConfig.from_dict({**OLD_DBT, "aug_paths_per_epoch": 256}).aug_paths_per_epoch == 256
    assert dbt_preset("tiny").aug_draw == "stream"
    assert dbt_preset("small").aug_paths_per_epoch == 0 and dbt_preset("ablation").aug_paths_per_epoch == 128
    assert dbt_preset("small").lam == 36.7 and dbt_preset("ablation").lam == 20.0  # calibrated; the old study's
    study, ablation = dbt_preset("study"), dbt_preset("ablation")  # issue 25's budget on the ablation loop
    assert (study.updates, study.batch_size, study.lam, study.aug_paths_per_epoch) == (1750, ablation.batch_size, 36.7, 0)
    assert SpeakerRunConfig.from_dict(OLD_SPEAKER) == SpeakerRunConfig(precision="bf16", select_split="val_mean")
    no_precision = {k: v for k, v in OLD_TRAIN.items() if k != "precision"}
    assert TrainConfig.from_dict(no_precision).precision == "fp32"  # before the field: fp32, as it ran
    assert preset("paper").precision == dbt_preset("tiny").precision == SpeakerRunConfig().precision == "auto"


@pytest.mark.parametrize("config", [*PRESETS.values(), *DBT_PRESETS.values(), SpeakerRunConfig()],
                         ids=lambda c: type(c).__name__)
def test_round_trip_through_json(config: RunConfig) -> None:
    back = type(config).from_dict(json.loads(json.dumps(config.to_dict())))
    assert back == config and isinstance(back.betas, tuple)


@pytest.mark.parametrize("cls", [TrainConfig, DBTConfig, SpeakerRunConfig])
def test_unknown_keys_are_refused_by_name(cls: type[RunConfig]) -> None:
    with pytest.raises(ValueError, match=rf"{cls.__name__}: unknown key\(s\) 'betta'"):
        cls.from_dict({**cls().to_dict(), "betta": [0.9, 0.99]})


def test_one_optimizer_block() -> None:
    block = {f.name for f in dataclasses.fields(RunConfig)}
    assert block == {"lr", "betas", "weight_decay", "grad_clip", "optimizer", "warmup_updates", "lr_decay",
                     "lr_min_ratio"}
    for cls in (TrainConfig, DBTConfig, SpeakerRunConfig):
        assert issubclass(cls, RunConfig)
        assert not block & set(cls.__dict__.get("__annotations__", {})), f"{cls.__name__} redeclares Adam fields"


def _train_args(out: Path, *flags: str) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    train_command.add_arguments(parser)
    return parser.parse_args(["--world", str(out), "--out", str(out), *flags])


def test_nav_resume_reads_todays_run_json(tmp_path: Path) -> None:
    (tmp_path / "run.json").write_text(json.dumps({"model": "seq2seq", "ablation": "no_vision", "world": "w",
                                                   "world_size": 1, "train_config": OLD_TRAIN, "model_config": {}}))
    config, model, ablation, changes = train_command.resolve_config(
        _train_args(tmp_path, "--resume", "--updates", "30001"))
    assert (model, ablation, config.updates) == ("seq2seq", "no_vision", 30001)
    assert dataclasses.replace(config, updates=30000) == dataclasses.replace(preset("paper"), precision="bf16",
                                                                             select_split="val_unseen")
    assert changes == {"updates": [30000, 30001]}


@pytest.mark.parametrize("flags, refused", [
    (["--seed", "3"], "--seed 3: the run in"), (["--batch-size", "8"], "--batch-size 8"),
    (["--betas", "0.9", "0.999"], "--betas"), (["--pretrain-updates", "5"], "--pretrain-updates 5"),
    (["--finetune-teacher-mix", "0.25"], "--finetune-teacher-mix"), (["--language-augment", "0.5"], "--language-augment"),
    (["--model", "cmt"], "--model cmt: the run in"), (["--ablation", "none"], "--ablation none"),
    (["--eval-episodes", "7"], "--eval-episodes 7"),
])
def test_nav_resume_refuses_every_recipe_change_by_name(tmp_path: Path, flags: list[str], refused: str) -> None:
    """One rule (commands/resume_rule.py): the recorded recipe is kept; --seed, --betas, --model and
    the rest used to be applied, or dropped, silently."""
    (tmp_path / "run.json").write_text(json.dumps({"model": "seq2seq", "ablation": "no_vision", "world": "w",
                                                   "world_size": 1, "train_config": OLD_TRAIN, "model_config": {}}))
    with pytest.raises(ValueError, match=refused):
        train_command.resolve_config(_train_args(tmp_path, "--resume", *flags))
    same = train_command.resolve_config(_train_args(tmp_path, "--resume", "--seed", "0", "--batch-size", "50"))
    assert same[3] == {}  # a flag that repeats the record changes nothing


def test_a_decaying_run_keeps_its_length_on_resume(tmp_path: Path) -> None:
    """--updates may change on resume, except where the lr decays to the run's end: another length
    would put the rest of the run on another curve."""
    decaying = {**OLD_TRAIN, "lr_decay": "cosine", "warmup_updates": 10}
    (tmp_path / "run.json").write_text(json.dumps({"model": "cmt", "ablation": "none", "world": "w",
                                                   "world_size": 1, "train_config": decaying, "model_config": {}}))
    with pytest.raises(ValueError, match="decays its lr .cosine. to its end"):
        train_command.resolve_config(_train_args(tmp_path, "--resume", "--updates", "9000"))
    assert train_command.resolve_config(_train_args(tmp_path, "--resume", "--lr", "1e-4"))[3] == {"lr": [0.0005, 1e-4]}


def test_allowed_resume_changes_are_recorded_in_run_json(tmp_path: Path) -> None:
    from crossmap_ros.commands.resume_rule import record_history
    from crossmap_ros.train.run_folder import RunFolder

    (tmp_path / "run.json").write_text(json.dumps({"model": "cmt", "ablation": "none", "world": "w",
                                                   "world_size": 1, "train_config": OLD_TRAIN, "model_config": {}}))
    _, _, _, changes = train_command.resolve_config(_train_args(tmp_path, "--resume", "--lr", "1e-4",
                                                                "--precision", "auto", "--eval-every", "50"))
    assert changes == {"lr": [0.0005, 1e-4], "precision": ["bf16", "auto"], "eval_every": [250, 50]}
    record_history(tmp_path, changes)
    RunFolder(tmp_path, {}, "state").write_run({"model": "cmt", "train_config": {}})  # the loop rewrites it
    history = json.loads((tmp_path / "run.json").read_text())["history"]
    assert len(history) == 1 and history[0]["changed"]["lr"] == [0.0005, 1e-4]


def test_dbt_and_speaker_resume_read_todays_run_json(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from crossmap_ros.train.dbt import run as dbt_run
    from crossmap_ros.train.speaker import run as speaker_run

    seen: dict[str, object] = {}

    class Recorder:
        def __init__(self, config: object, *args: object, **kwargs: object) -> None:
            seen[type(config).__name__] = config
            self.state, self.update = None, 0

        def run(self) -> dict:
            return {"navigation": {}, "speaker": {}}

    monkeypatch.setattr(dbt_run, "DBTRun", Recorder)
    monkeypatch.setattr(speaker_run, "SpeakerRun", Recorder)
    dbt_out, speaker_out = tmp_path / "dbt", tmp_path / "speaker"
    dbt_out.mkdir()
    speaker_out.mkdir()
    (dbt_out / "run.json").write_text(json.dumps({"dbt_config": OLD_DBT, "cmt_config": {}, "world": "w"}))
    (speaker_out / "run.json").write_text(json.dumps({"speaker_config": OLD_SPEAKER, "world": "w",
                                                      "cmt": None, "cmt_sha256": None}))
    for phase, out in (("dbt", dbt_out), ("speaker", speaker_out)):
        assert main(["train", "--phase", phase, "--world", str(tmp_path), "--out", str(out), "--resume"]) == 0
    assert seen == {"DBTConfig": dbt_preset("tiny", **DBTConfig.BEFORE_FIELD),
                    "SpeakerRunConfig": SpeakerRunConfig(precision="bf16", select_split="val_mean")}
    # the same rule as the nav phase: recipe flags refused by name, the allowed ones applied and recorded
    base = ["train", "--world", str(tmp_path), "--resume"]
    assert main([*base, "--phase", "dbt", "--out", str(dbt_out), "--seed", "5"]) == 2
    assert main([*base, "--phase", "dbt", "--out", str(dbt_out), "--variant", "type2"]) == 2
    assert main([*base, "--phase", "speaker", "--out", str(speaker_out), "--speaker-features", "raw_actions"]) == 2
    assert main([*base, "--phase", "dbt", "--out", str(dbt_out), "--variant", "dbt", "--lr", "1e-4"]) == 0
    assert seen["DBTConfig"].lr == 1e-4
    assert json.loads((dbt_out / "run.json").read_text())["history"][0]["changed"] == {"lr": [0.0005, 1e-4]}
    assert main([*base, "--phase", "speaker", "--out", str(speaker_out), "--updates", "7"]) == 0
    assert seen["SpeakerRunConfig"].updates == 7


def test_a_bad_key_in_run_json_is_a_clear_cli_error(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "run.json").write_text(json.dumps({"model": "cmt", "ablation": "none",
                                                   "train_config": {**OLD_TRAIN, "momentum": 0.5}}))
    assert main(["train", "--world", str(tmp_path), "--out", str(tmp_path), "--resume"]) == 2
    assert "TrainConfig: unknown key(s) 'momentum'" in capsys.readouterr().err


def test_one_max_steps_default() -> None:
    from crossmap_ros.model.contract import MAX_STEPS, InferenceContract

    assert TrainConfig().max_steps == DBTConfig().max_steps == SpeakerRunConfig().max_steps == MAX_STEPS
    assert InferenceContract().max_steps == MAX_STEPS


def test_tokenizer_width_is_the_models() -> None:
    """The trainer tokenises at TrainConfig.max_tokens before it builds the model: the two agree."""
    from crossmap_ros.train.config import MODEL_KINDS, model_config

    for config in (*PRESETS.values(), dataclasses.replace(preset("tiny"), model_overrides={"max_tokens": 64})):
        assert {model_config(kind, config, 8).max_tokens for kind in MODEL_KINDS} == {config.max_tokens}


def test_the_block_builds_adam_and_clips() -> None:
    import torch

    model = torch.nn.Linear(2, 1)
    model.bias.requires_grad_(False)
    adam = preset("paper").make_optimizer(model)
    assert adam.defaults["betas"] == (0.99, 0.9) and len(adam.param_groups[0]["params"]) == 1
    for clip, norm in ((0.0, 30.0), (1.0, 1.0)):  # 0: no clipping (DBT used to clip to norm 0)
        model.weight.grad = torch.tensor([[18.0, 24.0]])
        dataclasses.replace(preset("tiny"), grad_clip=clip).clip_gradients(model)
        assert float(model.weight.grad.norm()) == pytest.approx(norm, rel=1e-4)


@pytest.mark.parametrize("phase", ["dbt", "speaker"])
def test_phases_without_ranks_refuse_data_parallel(tmp_path: Path, phase: str,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    """`--phase dbt --nproc 2` used to run two whole DBT runs into one folder."""
    assert main(["train", "--phase", phase, "--world", str(tmp_path), "--out", str(tmp_path / "r"),
                 "--nproc", "2"]) == 2
    assert "only the nav phase trains data-parallel" in capsys.readouterr().err
