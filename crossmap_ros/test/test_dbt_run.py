"""DBT end to end on a tiny world: the lambda gates, what the CMS learns from, mutual training, the
human-row stream, exact resume, every variant through the CLI, and the low-resource subset."""

from __future__ import annotations

import csv
import json
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import torch
from safetensors.torch import load_file
from train_worlds import add_unlabeled_paths, make_grid_world

from crossmap_ros.cli import main
from crossmap_ros.model.precision import resolve_precision
from crossmap_ros.model.checkpoint import weights_digest
from crossmap_ros.model.describe import PathDescriber
from crossmap_ros.train import losses as losses_module
from crossmap_ros.train.data import stream_rows
from crossmap_ros.train import driver as driver_module
from crossmap_ros.train.dbt import run as dbt_module
from crossmap_ros.train.dbt.run import DBTRun
from crossmap_ros.train.dbt.config import DBTConfig, dbt_preset
from crossmap_ros.model.instruction_text import readable_instruction
from crossmap_ros.model.speaker import CrossMapSpeaker
from crossmap_ros.train.dbt.data import UNLABELED_PREFIX, duplicate_rate
from crossmap_ros.world.r2r import load_r2r

torch.set_num_threads(1)


@pytest.fixture(scope="module")
def world_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The grid world plus unlabeled augmentation paths (the train paths without instructions)."""
    return add_unlabeled_paths(make_grid_world(tmp_path_factory.mktemp("grid")))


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


def test_the_dbt_loop_records_its_resolved_precision(lam0: DBTRun) -> None:
    """DBT used to accept --precision and run fp32 whatever it said; now it resolves and records it."""
    here = resolve_precision("auto", "cpu").to_dict()
    out = lam0.folder.out
    assert lam0.config.precision == "auto" and lam0.precision.to_dict() == here
    assert json.loads((out / "run.json").read_text())["precision"] == here
    assert json.loads((out / "results.json").read_text())["precision"] == here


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
    # every epoch's 12 decodes (6 GT + 6 aug, all kept at lambda 0) with their duplicate share
    labelings = results["synthetic_instructions"]["labelings"]
    assert [(e["epoch"], e["decoded"]) for e in labelings] == [(1, 12), (2, 12)]
    last = [p["instruction"] for p in lam0.state.gt_pool + lam0.state.aug_pool]
    assert labelings[-1]["duplicate_rate"] == round(duplicate_rate(last), 4)
    assert [float(r["synthetic_duplicates"]) for r in epochs[1:]] == [e["duplicate_rate"] for e in labelings]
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


def test_speaker_learns_only_from_rows_that_pass_the_route_filter(world_dir: Path, tmp_path: Path,
                                                                monkeypatch: pytest.MonkeyPatch) -> None:
    seen: list[tuple[int, int]] = []
    real_mask, real_loss = dbt_module.speaker_rows_mask, dbt_module.speaker_loss

    def every_other_fails(*args, **kwargs) -> np.ndarray:
        ok = real_mask(*args, **kwargs)
        ok[::2] = False  # declare half of the rollouts failed, whatever they did
        return ok

    monkeypatch.setattr(dbt_module, "speaker_rows_mask", every_other_fails)
    run = DBTRun(dbt_preset("tiny", lam=101.0, speaker_gt_paths=False), world_dir, tmp_path / "r", progress=False)

    def spy(speaker, batch, *args, **kwargs):
        seen.append((run.counters.update, batch.features.shape[0]))
        return real_loss(speaker, batch, *args, **kwargs)

    monkeypatch.setattr(dbt_module, "speaker_loss", spy)
    run.run()
    c = run.config
    finetune = [r for r in _rows(tmp_path / "r" / "train.csv") if r["phase"] == "finetune"]
    by_update = {u + 1: n for u, n in seen if u >= c.pretrain_updates}
    assert len(finetune) == c.epochs * c.epoch_updates
    for r in finetune:
        passed = int(r["speaker_rows"])
        assert passed <= c.batch_size // 2  # the even rows never count
        assert by_update.get(int(r["update"]), 0) == passed
    assert sum(n for u, n in seen if u < c.pretrain_updates) == c.pretrain_updates * c.batch_size

    monkeypatch.setattr(dbt_module, "speaker_rows_mask", lambda *a, **k: np.zeros(len(a[1]), dtype=bool))
    run = DBTRun(dbt_preset("tiny", lam=101.0, epochs=1, speaker_gt_paths=False), world_dir, tmp_path / "none", progress=False)
    run.run()
    assert run.state.speaker_steps == c.pretrain_updates  # no row passed: no CMS update after pre-training


@pytest.mark.parametrize(("masks", "bidirectional_share"), [("alternating", 0.5), ("causal", 0.0)])
def test_speaker_masks_set_how_many_cms_updates_train_generation(world_dir: Path, tmp_path: Path,
                                                                 monkeypatch: pytest.MonkeyPatch, masks: str,
                                                                 bidirectional_share: float) -> None:
    modes: list[str] = []
    real_loss = dbt_module.speaker_loss

    def spy(speaker, batch, mode, *args, **kwargs):
        modes.append(mode)
        return real_loss(speaker, batch, mode, *args, **kwargs)

    monkeypatch.setattr(dbt_module, "speaker_loss", spy)
    run = _run(world_dir, tmp_path / "r", lam=101.0, epochs=0, pretrain_updates=4, speaker_masks=masks)
    assert len(modes) == run.state.speaker_steps == 4
    assert modes.count("bidirectional") == bidirectional_share * len(modes)
    assert set(modes) <= {"causal", "bidirectional"}


def test_teacher_executed_steps_never_feed_the_speaker(world_dir: Path, tmp_path: Path,
                                                       monkeypatch: pytest.MonkeyPatch) -> None:
    """At teacher_mix 1 every DAgger rollout is the teacher's walk; the CMS must still learn only
    from the CMT's own rollouts (teacher_mix 0), paired with the same rows' instructions."""
    made: list[tuple[object, float, list[int]]] = []
    for module in (dbt_module, losses_module):
        def spy(model, env, data, rows, *args, real=module.rollout, **kwargs):
            trajectories, rec = real(model, env, data, rows, *args, **kwargs)
            made.append((rec, kwargs.get("teacher_mix", 0.0), list(rows)))
            return trajectories, rec

        monkeypatch.setattr(module, "rollout", spy)
    monkeypatch.setattr(dbt_module, "speaker_rows_mask", lambda t, traj, *a, **k: np.ones(len(traj), dtype=bool))
    fed: list[tuple[object, list[int]]] = []
    real_batch = dbt_module.speaker_batch

    def batch_spy(features, rec, data, rows, device):
        if run.counters.update >= run.config.pretrain_updates:
            fed.append((rec, list(rows)))
        return real_batch(features, rec, data, rows, device)

    monkeypatch.setattr(dbt_module, "speaker_batch", batch_spy)
    run = DBTRun(dbt_preset("tiny", lam=101.0, finetune_teacher_mix=1.0, speaker_gt_paths=False),
                 world_dir, tmp_path / "r",
                 progress=False)
    run.run()
    assert len(fed) == run.config.epochs * run.config.epoch_updates
    for rec, rows in fed:  # made by a rollout without teacher, of the rows whose text it gets
        assert [(mix, made_rows) for r, mix, made_rows in made if r is rec] == [(0.0, rows)]
    finetune = [r for r in _rows(tmp_path / "r" / "train.csv") if r["phase"] == "finetune"]
    assert all(int(r["rollout_success"]) == run.config.batch_size for r in finetune)  # the DAgger walks
    assert run.state.speaker_rollout_seconds > 0


@pytest.mark.parametrize("mutual", [True, False])
def test_speaker_loss_reaches_the_cmt_only_when_mutual(world_dir: Path, tmp_path: Path,
                                                        monkeypatch: pytest.MonkeyPatch, mutual: bool) -> None:
    """With the CMT's own loss zeroed, a pre-training step moves the CMT only through the speaker's
    loss on o_a: when mutual, exactly the layers below o_a (action_in, action_pos, action_layer1)
    move; frozen, the CMT stays untouched while the speaker learns."""
    run = DBTRun(dbt_preset("tiny", mutual=mutual), world_dir, tmp_path / "r", progress=False)
    monkeypatch.setattr(dbt_module, "pretrain_loss",
                        lambda model, *a, **k: sum(p.sum() for p in model.parameters()) * 0.0)
    cmt_before = {k: v.clone() for k, v in run.cmt.state_dict().items()}
    speaker_before = {k: v.clone() for k, v in run.speaker.state_dict().items()}
    run._pretrain_step()
    moved = {k for k, v in run.cmt.state_dict().items() if not torch.equal(v, cmt_before[k])}
    assert any(not torch.equal(v, speaker_before[k]) for k, v in run.speaker.state_dict().items())
    if mutual:
        assert any(k.startswith("action_layer1.") for k in moved)
        assert all(k.startswith(("action_in.", "action_pos.", "action_layer1.")) for k in moved)
    else:
        assert moved == set()


def test_human_rows_never_repeat_before_all_are_used(world_dir: Path, tmp_path: Path,
                                                     monkeypatch: pytest.MonkeyPatch) -> None:
    """Pre-training then fine-tuning with synthetic pairs (a smaller human share): the human rows
    are one stream, each row drawn once before any repeats."""
    run = DBTRun(dbt_preset("tiny", lam=0.0), world_dir, tmp_path / "r", progress=False)
    train = run.data["train"]
    drawn: list[np.ndarray] = []
    for name in ("pretrain_loss", "finetune_rollout_loss"):
        def spy(model, env, data, rows, *args, real=getattr(dbt_module, name), **kwargs):
            if data is train:
                drawn.append(np.asarray(rows).copy())
            return real(model, env, data, rows, *args, **kwargs)

        monkeypatch.setattr(dbt_module, name, spy)
    run.run()
    c = run.config
    sizes = [len(r) for r in drawn]
    assert sizes[: c.pretrain_updates] == [c.batch_size] * c.pretrain_updates
    assert min(sizes[c.pretrain_updates :]) < c.batch_size  # synthetic pairs took part of the batch
    rows = np.concatenate(drawn)
    assert len(rows) <= len(train) and len(set(rows.tolist())) == len(rows)
    np.testing.assert_array_equal(rows, stream_rows(len(train), 0, len(rows), c.seed))
    assert run.state.human_rows_used == len(rows)


def test_type2_masks_the_path_only_in_pretraining(world_dir: Path, tmp_path: Path,
                                                  monkeypatch: pytest.MonkeyPatch) -> None:
    run = DBTRun(dbt_preset("tiny", variant="type2"), world_dir, tmp_path / "r", progress=False)
    phases: list[int] = []
    real = run.cmt.sample_path_mask
    monkeypatch.setattr(run.cmt, "sample_path_mask",
                        lambda *a, **k: phases.append(run.config.epoch_of(run.counters.update)) or real(*a, **k))
    run.run()
    assert phases == [0] * run.config.pretrain_updates


def test_resume_continues_exactly(world_dir: Path, tmp_path: Path, lam0: DBTRun,
                                  monkeypatch: pytest.MonkeyPatch) -> None:
    whole = lam0
    for stop_at in (2, 6):  # in pre-training, then inside DBT epoch 1 (pools in the state)
        run = DBTRun(dbt_preset("tiny", lam=0.0), world_dir, tmp_path / "split", progress=False,
                     resume=True)
        budget = SimpleNamespace(spent=lambda run=run, stop_at=stop_at: run.counters.update >= stop_at)
        with monkeypatch.context() as patch:
            patch.setattr(driver_module, "TimeBudget", lambda max_minutes, budget=budget: budget)
            assert run.run() == {}
        assert run.counters.update == stop_at
        if stop_at == 2:  # a state file from before the human-row cursor: derived from the update
            state_file = tmp_path / "split" / "last" / "run_state.json"
            saved = json.loads(state_file.read_text())
            assert saved["phase"].pop("human_rows_used") == 2 * run.config.batch_size
            state_file.write_text(json.dumps(saved))
    resumed = DBTRun(dbt_preset("tiny", lam=0.0), world_dir, tmp_path / "split", progress=False,
                          resume=True)
    resumed.run()
    assert resumed.counters.update == whole.counters.update
    for part in ("cmt", "cmt/speaker"):
        a = load_file(str(whole.folder.out / part / "model.safetensors"))
        b = load_file(str(tmp_path / "split" / part / "model.safetensors"))
        for name in a:
            torch.testing.assert_close(a[name], b[name], msg=f"{part}: {name}")
    assert _rows(whole.folder.out / "train.csv")[-1]["cmt_loss"] == _rows(tmp_path / "split" / "train.csv")[-1]["cmt_loss"]
    assert len(_rows(tmp_path / "split" / "epochs.csv")) == 3


def test_speaker_gt_paths_keep_the_cms_learning_when_no_rollout_passes(world_dir: Path, tmp_path: Path,
                                                                     monkeypatch: pytest.MonkeyPatch) -> None:
    """With every own rollout declared failed, the paper's recipe gives the CMS nothing to learn
    from in fine-tuning; `speaker_gt_paths` feeds it the batch's reference paths each update, paired
    with their own instructions (the rows' texts)."""
    monkeypatch.setattr(dbt_module, "speaker_rows_mask", lambda *a, **k: np.zeros(len(a[1]), dtype=bool))
    fed: list[tuple[int, list[int]]] = []
    real_batch = dbt_module.speaker_batch

    def batch_spy(features, rec, data, rows, device):
        if run.counters.update >= run.config.pretrain_updates:
            fed.append((rec.step_mask.shape[0], list(rows)))
        return real_batch(features, rec, data, rows, device)

    monkeypatch.setattr(dbt_module, "speaker_batch", batch_spy)
    run = DBTRun(dbt_preset("tiny", lam=101.0, speaker_gt_paths=True), world_dir, tmp_path / "r", progress=False)
    run.run()
    c = run.config
    finetune = [r for r in _rows(tmp_path / "r" / "train.csv") if r["phase"] == "finetune"]
    assert run.state.speaker_steps == c.updates  # one CMS update per CMT update, fine-tuning included
    assert all(int(r["speaker_rows"]) == c.batch_size and r["speaker_loss"] for r in finetune)
    assert len(fed) == len(finetune) and all(n == len(rows) == c.batch_size for n, rows in fed)
    assert json.loads((tmp_path / "r" / "run.json").read_text())["dbt_config"]["speaker_gt_paths"] is True
    for variant, flags in (("type2", ["--speaker-gt-paths"]), ("bt", ["--no-speaker-gt-paths"]),
                           ("bt", ["--speaker-masks", "causal"]), ("type1", ["--speaker-features", "raw_actions"])):
        with pytest.raises(SystemExit, match=flags[0].replace("--no-", "--")):
            main(["train", "--phase", "dbt", "--dbt-config", "tiny", "--variant", variant, *flags,
                  "--world", str(world_dir), "--out", str(tmp_path / variant), "--no-progress"])


@pytest.mark.parametrize(("variant", "extra"), [("type1", []), ("type2", []), ("bt", []), ("dbt", []),
                                              ("dbt", ["--frozen-o-a"]), ("dbt", ["--no-speaker-gt-paths"]),
                                              ("dbt", ["--frozen-o-a", "--speaker-features", "raw_actions"])])
def test_cli_runs_every_variant(world_dir: Path, tmp_path: Path, variant: str, extra: list[str]) -> None:
    out = tmp_path / variant
    assert main(["train", "--phase", "dbt", "--dbt-config", "tiny", "--variant", variant, *extra,
                 "--world", str(world_dir), "--out", str(out), "--no-progress"]) == 0
    results = json.loads((out / "results.json").read_text())
    assert results["variant"] == variant and results["updates"] == 10
    assert bool(results["speaker"]) == (variant in ("bt", "dbt"))
    config = json.loads((out / "run.json").read_text())["dbt_config"]
    assert config["mutual"] == ("--frozen-o-a" not in extra)
    assert config["speaker_gt_paths"] == ("--no-speaker-gt-paths" not in extra)  # on by default
    if variant == "bt":
        assert results["speaker_seconds"] > 0
        assert [int(r["aug_labeled"]) for r in _rows(out / "epochs.csv")[1:]] == [12, 12]
    if variant == "dbt":
        assert results["speaker_updates"] >= 4  # every pre-training update trains the CMS
        features = "raw_actions" if "raw_actions" in extra else "cmt_o_a"
        state = json.loads((out / "cmt" / "speaker" / "trainer_state.json").read_text())
        assert config["speaker_features"] == features and state["features"] == features
        assert ("cmt_sha256" in state) == (features == "cmt_o_a")  # a raw_actions CMS pairs with any CMT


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


def _drawn(run: DBTRun, monkeypatch: pytest.MonkeyPatch) -> list[tuple[int, int]]:
    """(human rows, synthetic rows) of each fine-tuning update of `run`, as the losses receive them."""
    drawn: dict[int, list[int]] = {}
    for name, slot in (("finetune_rollout_loss", 0), ("finetune_loss", 1)):
        def spy(model, env, data, rows, *args, real=getattr(dbt_module, name), slot=slot, **kwargs):
            drawn.setdefault(run.counters.update, [0, 0])[slot] = len(rows)
            return real(model, env, data, rows, *args, **kwargs)

        monkeypatch.setattr(dbt_module, name, spy)
    run.run()
    return [tuple(drawn[u]) for u in sorted(drawn)]


@pytest.mark.parametrize(("share", "synthetic"), [(0.0, 0), (0.34, 2), (0.5, 3), (0.84, 5)])
def test_synthetic_share_sets_the_rows_drawn_from_a_large_pool(world_dir: Path, tmp_path: Path, share: float,
                                                               synthetic: int, monkeypatch: pytest.MonkeyPatch) -> None:
    """Every augmentation path labeled (24 + 6 GT pairs over 3 updates: 10 an update available):
    floor(share x 6) rows of each batch are synthetic, the rest the next human rows."""
    run = DBTRun(dbt_preset("tiny", lam=0.0, aug_paths_per_epoch=0, synthetic_share=share, epochs=1), world_dir,
                 tmp_path / "r", progress=False)
    c = run.config
    assert _drawn(run, monkeypatch) == [(c.batch_size - synthetic, synthetic)] * c.epoch_updates
    finetune = [r for r in _rows(tmp_path / "r" / "train.csv") if r["phase"] == "finetune"]
    assert [int(r["synthetic_rows"]) for r in finetune] == [synthetic] * c.epoch_updates
    assert run.state.human_rows_used == c.updates * c.batch_size - c.epoch_updates * synthetic
    for bad in (1.0, -0.1):
        with pytest.raises(ValueError, match="synthetic_share"):
            dbt_preset("tiny", synthetic_share=bad)


def _spy_decodes(monkeypatch: pytest.MonkeyPatch) -> list[list[str]]:
    """The path ids of each decoding call the DBT loop makes."""
    calls: list[list[str]] = []
    real_describe = dbt_module.describe_items

    def describe_spy(speaker, features, tokenizer, tables, data, rows, *args, **kwargs):
        calls.append([str(data.items[r].episode.path_id) for r in rows])
        return real_describe(speaker, features, tokenizer, tables, data, rows, *args, **kwargs)

    monkeypatch.setattr(dbt_module, "describe_items", describe_spy)
    return calls


def test_labeling_streams_through_every_unlabeled_path_as_the_batches_take_them(
        world_dir: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture) -> None:
    """aug_paths_per_epoch 0: an open epoch labels what its batches take (5 synthetic rows x 3
    updates = 15, less the 6 GT pairs = 9), the next paths of one stream through the 42
    unlabeled paths (R2R_aug's 24 and the 18 train paths a 0.25 subset leaves), DECODE_BATCH at a
    time with a progress bar: no path twice before all 42 are labeled, and each pair trains once."""
    monkeypatch.setattr(dbt_module, "DECODE_BATCH", 4)
    calls = _spy_decodes(monkeypatch)
    trained: list[int] = []
    real_loss = dbt_module.finetune_loss

    def loss_spy(model, env, data, rows, *args, **kwargs):
        trained.extend(int(r) for r in rows)
        return real_loss(model, env, data, rows, *args, **kwargs)

    monkeypatch.setattr(dbt_module, "finetune_loss", loss_spy)
    run = DBTRun(dbt_preset("tiny", lam=0.0, aug_paths_per_epoch=0, human_fraction=0.25, synthetic_share=0.84,
                           epochs=5), world_dir, tmp_path / "r")
    c = run.config
    assert len(run.aug_episodes) == 42 and c.synthetic_capacity == 15
    run.run()
    epochs = _rows(tmp_path / "r" / "epochs.csv")
    assert [int(r["aug_labeled"]) for r in epochs[1:]] == [9] * c.epochs
    assert [len(ids) for ids in calls] == [4, 2, 4, 4, 1] * c.epochs  # DBT (2)'s 6 GT paths, then 9 in 3 decodes
    aug_ids = [str(ep.path_id) for ep in run.aug_episodes]
    labeled = [i for ids in calls for i in ids if i in set(aug_ids)]
    assert len(labeled) == 45 and sorted(labeled[:42]) == sorted(aug_ids)
    assert run.state.aug_paths_used == 45
    for epoch in range(c.epochs):  # the epoch's 15 pairs, each once
        assert sorted(trained[epoch * 15:(epoch + 1) * 15]) == list(range(15))
    assert "label aug" in capsys.readouterr().err


def test_labeling_the_whole_set_or_a_fresh_sample_each_epoch(world_dir: Path, tmp_path: Path) -> None:
    """A count of at least the set's size labels all 42 each epoch; `sample` with 0 is the loop
    before the stream (the whole set each epoch); BT-only labels what all its epochs take, once."""
    for name, config in (("all", {"aug_paths_per_epoch": 1000}), ("sample", {"aug_paths_per_epoch": 0, "aug_draw": "sample"})):
        run = DBTRun(dbt_preset("tiny", lam=0.0, human_fraction=0.25, **config), world_dir,
                     tmp_path / name, progress=False)
        run.run()
        assert [int(r["aug_labeled"]) for r in _rows(tmp_path / name / "epochs.csv")[1:]] == [42] * run.config.epochs
        assert sorted(p["path_id"] for p in run.state.aug_pool) == sorted(f"aug{ep.path_id}" for ep in run.aug_episodes)
    bt = DBTRun(dbt_preset("tiny", variant="bt", aug_paths_per_epoch=0, human_fraction=0.25), world_dir,
                tmp_path / "bt", progress=False)
    bt.run()
    taken = bt.config.synthetic_capacity * bt.config.epochs
    assert [int(r["aug_labeled"]) for r in _rows(tmp_path / "bt" / "epochs.csv")[1:]] == [taken] * 2
    assert len({p["path_id"] for p in bt.state.aug_pool}) == taken
    with pytest.raises(ValueError, match="aug_paths_per_epoch"):
        dbt_preset("tiny", aug_paths_per_epoch=-1)
    with pytest.raises(ValueError, match="aug_draw"):
        dbt_preset("tiny", aug_draw="all")


def test_synthetic_instructions_are_decoded_as_the_shipped_speaker_decodes(lam0: DBTRun,
                                                                          monkeypatch: pytest.MonkeyPatch) -> None:
    """The CMS labels paths with the speaker node's decoding (PathDescriber: beam 3, 4-gram
    blocking, length penalty 1) under the run's precision: the same call of the one decoder and,
    under the same autocast, the same text, path for path."""
    calls: list[tuple] = []
    real_generate = CrossMapSpeaker.generate

    def spy(self, o_a, path_mask, tokenizer, beam_size=1, max_len=None, length_penalty=1.0, no_repeat_ngram=0,
            stop=None):
        bf16 = torch.is_autocast_enabled("cpu") and torch.get_autocast_dtype("cpu") == torch.bfloat16
        calls.append((beam_size, max_len, length_penalty, no_repeat_ngram, "bf16" if bf16 else "fp32"))
        return real_generate(self, o_a, path_mask, tokenizer, beam_size, max_len, length_penalty, no_repeat_ngram,
                             stop)

    monkeypatch.setattr(CrossMapSpeaker, "generate", spy)
    episodes = lam0.aug_episodes[:10]
    labels = [readable_instruction(p.instruction) for p in lam0._label(episodes, "aug")]
    ours = set(calls)
    calls.clear()
    describer = PathDescriber(lam0.speaker, lam0.cmt)
    with lam0.autocast():
        assert describer.describe_episodes(lam0.world, episodes) == labels
    assert ours == set(calls) == {(3, None, 1.0, 4, lam0.precision.used)}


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


def _kept_paths(run: DBTRun) -> set[str]:
    return {str(item.episode.path_id) for item in run.data["train"].items}


def test_low_resource_subset_is_fixed_nested_and_sized(world_dir: Path, tmp_path: Path) -> None:
    """Every seed and variant of a fraction trains on the same human instructions; the 25 % paths
    lie inside the 50 % paths; the rest join R2R_aug; 1.0 keeps today's data untouched."""
    full = DBTRun(dbt_preset("tiny"), world_dir, tmp_path / "full", progress=False)
    world_aug = load_r2r(world_dir / "r2r" / "R2R_aug.json")
    assert full.subset is None and len(full.data["train"]) == 48  # 24 paths x 2 instructions
    assert [str(ep.path_id) for ep in full.aug_episodes] == [str(ep.path_id) for ep in world_aug]
    assert full.human_data == {"fraction": 1.0, "kept_paths": 24, "kept_instructions": 48,
                               "train_paths": 24, "train_instructions": 48, "unlabeled_paths": 0}
    runs = [DBTRun(dbt_preset("tiny", variant=v, seed=seed, human_fraction=0.25), world_dir, tmp_path / f"{v}{seed}",
                   progress=False) for v, seed in (("dbt", 0), ("dbt", 1), ("type1", 0), ("bt", 2))]
    kept = _kept_paths(runs[0])
    assert all(_kept_paths(r) == kept for r in runs)
    assert all([i.instr_id for i in r.data["train"].items] == [i.instr_id for i in runs[0].data["train"].items]
               for r in runs)
    assert len(runs[0].data["train"]) == 12 and len(kept) == 6  # 25 % of 48 instructions, whole paths
    assert runs[0].human_data["kept_instructions"] == 12 and runs[0].human_data["unlabeled_paths"] == 18
    half = DBTRun(dbt_preset("tiny", human_fraction=0.5), world_dir, tmp_path / "half", progress=False)
    assert kept < _kept_paths(half) < _kept_paths(full)
    unlabeled = {str(ep.path_id) for ep in runs[0].aug_episodes[len(world_aug):]}
    assert unlabeled == {f"{UNLABELED_PREFIX}{p}" for p in _kept_paths(full) - kept}
    assert all(ep.instructions == [] for ep in runs[0].aug_episodes)


def test_unlabeled_paths_reach_the_speaker_and_never_the_cmts_human_rows(world_dir: Path, tmp_path: Path,
                                                                        monkeypatch: pytest.MonkeyPatch) -> None:
    run = DBTRun(dbt_preset("tiny", lam=0.0, human_fraction=0.25, aug_paths_per_epoch=64), world_dir,
                 tmp_path / "r", progress=False)
    train, kept = run.data["train"], _kept_paths(run)
    human: set[str] = set()
    for name in ("pretrain_loss", "finetune_rollout_loss"):
        def spy(model, env, data, rows, *args, real=getattr(dbt_module, name), **kwargs):
            assert data is train  # synthetic pairs go through finetune_loss
            human.update(str(data.items[r].episode.path_id) for r in rows)
            return real(model, env, data, rows, *args, **kwargs)

        monkeypatch.setattr(dbt_module, name, spy)
    labeled: set[str] = set()
    real_label = run._label
    monkeypatch.setattr(run, "_label", lambda episodes, prefix: labeled.update(str(e.path_id) for e in episodes)
                        or real_label(episodes, prefix))
    described: list[str] = []
    real_describe = dbt_module.describe_items

    def describe_spy(speaker, features, tokenizer, tables, data, rows, *args, **kwargs):
        described.extend(str(data.items[r].episode.path_id) for r in rows)
        return real_describe(speaker, features, tokenizer, tables, data, rows, *args, **kwargs)

    monkeypatch.setattr(dbt_module, "describe_items", describe_spy)
    run.run()
    assert human and human <= kept
    assert {f"{UNLABELED_PREFIX}{p}" for p in _kept_paths(DBTRun(dbt_preset("tiny"), world_dir, tmp_path / "f",
                                                                  progress=False)) - kept} <= labeled
    gt_described = [p for p in described if not p.startswith(("a", UNLABELED_PREFIX))]
    assert gt_described and set(gt_described) <= kept  # DBT (2) describes only paths with references
    assert all(p["path_id"].removeprefix("gt") in kept for p in run.state.gt_pool)
    summary = json.loads((tmp_path / "r" / "results.json").read_text())["human_data"]
    assert summary == json.loads((tmp_path / "r" / "run.json").read_text())["human_data"]
    assert (summary["fraction"], summary["kept_paths"], summary["kept_instructions"]) == (0.25, 6, 12)


def test_cli_human_fraction_is_recorded_and_validated(world_dir: Path, tmp_path: Path) -> None:
    out = tmp_path / "bt"
    assert main(["train", "--phase", "dbt", "--dbt-config", "tiny", "--variant", "bt", "--human-fraction", "0.25",
                 "--world", str(world_dir), "--out", str(out), "--no-progress"]) == 0
    assert json.loads((out / "run.json").read_text())["dbt_config"]["human_fraction"] == 0.25
    assert json.loads((out / "results.json").read_text())["human_data"]["kept_instructions"] == 12
    for bad in ("0", "1.5"):
        with pytest.raises(SystemExit):
            main(["train", "--phase", "dbt", "--human-fraction", bad, "--world", str(world_dir),
                  "--out", str(tmp_path / "x")])
    with pytest.raises(ValueError, match="human_fraction"):
        dbt_preset("tiny", human_fraction=0.0)


def test_run_json_without_human_fraction_resumes_with_all_human_data() -> None:
    saved = dbt_preset("ablation").to_dict()
    del saved["human_fraction"]
    assert DBTConfig.from_dict(saved).human_fraction == 1.0


def test_a_cms_on_the_initial_o_a_reads_a_cmt_no_update_touches(world_dir: Path, tmp_path: Path,
                                                                capsys: pytest.CaptureFixture[str]) -> None:
    """cmt_o_a_init: the CMS reads o_a of the CMT as seeded while the CMT trains; the describer
    reads the same copy from beside the speaker, export refuses the pair, and mutual is refused."""
    with pytest.raises(ValueError, match="--frozen-o-a"):
        dbt_preset("tiny", speaker_features="cmt_o_a_init")
    run = _run(world_dir, tmp_path / "r", speaker_features="cmt_o_a_init", mutual=False, lam=0.0)
    seeded = DBTRun(dbt_preset("tiny", speaker_features="cmt_o_a_init", mutual=False), world_dir, tmp_path / "s",
                    progress=False).cmt.state_dict()
    kept, trained = run.initial_cmt.state_dict(), run.cmt.state_dict()
    assert all(torch.equal(kept[k], seeded[k]) for k in seeded)
    assert any(not torch.equal(kept[k], trained[k]) for k in trained)
    speaker_dir = tmp_path / "r" / "cmt" / "speaker"
    state = json.loads((speaker_dir / "trainer_state.json").read_text())
    assert state["features"] == "cmt_o_a_init" and state["cmt_sha256"] == weights_digest(speaker_dir / "initial_cmt")
    describer = PathDescriber.from_checkpoints(tmp_path / "r" / "cmt")
    assert all(torch.equal(describer.cmt.state_dict()[k], seeded[k]) for k in seeded)
    assert main(["export-model", "--checkpoint", str(tmp_path / "r" / "cmt"), "--speaker", str(speaker_dir),
                 "--world", str(world_dir), "--out", str(tmp_path / "shipped"), "--command", "test"]) != 0
    assert "never-trained CMT" in capsys.readouterr().err
