"""`crossmap export-model` and the shipped-model lookup: compact files, faithful reload, digest checks,
a model card from measured numbers, and every default-model user (describe, demo drawing) on a tiny run."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch
from safetensors import safe_open

from crossmap_ros.cli import main
from crossmap_ros.commands import demo
from crossmap_ros.model.checkpoint import load_model, load_trainer_state, weights_digest
from crossmap_ros.model.checkpoint import CheckpointError
from crossmap_ros.model.compact import StoredWeightsError, minilm_word_digest
from crossmap_ros.model.export import export_pair
from crossmap_ros.model.language import load_minilm_embeddings
from crossmap_ros.model.shipped import ENV_VAR, ShippedModelMissing, default_checkpoint, default_speaker
from crossmap_ros.eval.rollouts.scoring import NavigatorScorer
from crossmap_ros.world.procedural import generate_world
from crossmap_ros.world.spoken import REWRITES
from crossmap_ros.world.world import World

torch.set_num_threads(1)
KW = dict(seed=7, houses=4, paths_per_house=12, val_seen_per_house=3, progress=False)


@pytest.fixture(scope="module")
def exported(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("export")
    world, run, spk, out = root / "world", root / "run", root / "spk", root / "shipped"
    generate_world(world, **KW)
    assert main(["train", "--world", str(world), "--config", "tiny", "--updates", "6", "--out", str(run),
                 "--no-progress"]) == 0
    assert main(["train", "--phase", "speaker", "--world", str(world), "--cmt", str(run / "best"), "--out", str(spk),
                 "--speaker-size", "tiny", "--updates", "4", "--eval-every", "4", "--eval-paths", "4",
                 "--no-progress"]) == 0
    assert main(["export-model", "--checkpoint", str(run / "best"), "--speaker", str(spk / "speaker"),
                 "--world", str(world), "--out", str(out), "--command", "crossmap train --config tiny (test)"]) == 0
    return {"world": world, "run": run, "speaker": spk / "speaker", "out": out}


def test_export_stores_compact_fp16_weights_without_the_frozen_word_table(exported) -> None:
    """The CMT's frozen MiniLM table is dropped; the tiny speaker's own trained 16-d table is kept."""
    out = exported["out"]
    for part, frozen in (("cmt", True), ("speaker", False)):
        with safe_open(str(out / part / "model.safetensors"), framework="pt") as f:
            names = list(f.keys())
            assert ("words.word.weight" not in names) == frozen
            assert {f.get_tensor(n).dtype for n in names if f.get_tensor(n).is_floating_point()} == {torch.float16}
        rebuilt = json.loads((out / part / "config.json").read_text())["storage"]["rebuilt"]
        assert rebuilt == ({"words.word.weight": {"source": "minilm_word_embeddings", "sha256": minilm_word_digest()}}
                           if frozen else {})
    size = (out / "cmt" / "model.safetensors").stat().st_size
    assert size < 0.1 * (exported["run"] / "best" / "model.safetensors").stat().st_size


def test_exported_models_reload_to_the_originals(exported) -> None:
    for original, part in ((exported["run"] / "best", "cmt"), (exported["speaker"], "speaker")):
        mine, theirs = load_model(original).state_dict(), load_model(exported["out"] / part).state_dict()
        if part == "cmt":
            assert torch.equal(theirs["words.word.weight"], load_minilm_embeddings()["word"])
        for name, tensor in mine.items():
            assert theirs[name].dtype == tensor.dtype
            assert torch.allclose(theirs[name], tensor, atol=2e-3 * max(1.0, float(tensor.abs().max()))), name
    state = load_trainer_state(exported["out"] / "speaker")
    assert state["cmt_sha256"] == weights_digest(exported["out"] / "cmt")  # the describer's tie holds


def test_card_and_metrics_are_measured_on_the_exported_pair(exported) -> None:
    out = exported["out"]
    report = json.loads((out / "metrics.json").read_text())
    metrics, prov = report["metrics"], report["provenance"]
    world = World.load(exported["world"])
    original = NavigatorScorer(world, exported["run"] / "best").score(world.split("val_unseen"))
    assert abs(metrics["navigator"]["val_unseen"]["SR"] - original["SR"]) <= 0.06  # fp16 storage
    assert metrics["navigator"]["val_unseen"]["count"] == original["count"]
    assert set(metrics["robustness"]) == set(REWRITES)  # misheard included
    speaker = metrics["speaker"]["val_unseen"]
    assert "rooms_on_path" in speaker["rooms"] and speaker["rooms_human"]["rooms_on_path"] > 0.9  # NaN: names none
    assert speaker["walkable_human"]["first_move_agrees"] == 1.0 and speaker["walkable_human"]["complete"] == 1.0
    assert 0.0 <= speaker["walkable"]["first_move_agrees"] <= 1.0
    assert metrics["stale_check"]["count"] == min(200, original["count"])
    assert prov["world"]["seed"] == KW["seed"] and prov["commands"] == ["crossmap train --config tiny (test)"]
    card = (out / "MODEL.md").read_text()
    for needle in ("crossmap train --config tiny (test)", "## Navigator", "val_unseen", "rooms on path",
                   "followability", "Stale check", "crossmap export-model --checkpoint", "first move agrees"):
        assert needle in card, needle


def test_the_card_names_files_digests_and_how_instructions_are_read(exported) -> None:
    out = exported["out"]
    report = json.loads((out / "metrics.json").read_text())
    digests = report["provenance"]["storage"]["weights_sha256"]
    assert digests == {"cmt": weights_digest(out / "cmt"), "speaker": weights_digest(out / "speaker")}
    assert {"cmt/step.onnx", "cmt/lexicon.json"} <= set(report["provenance"]["storage"]["files"])
    reading = report["metrics"]["reading"]
    assert reading["lexicon_words"] > 10 and reading["lexicon_phrases"] > 10 and reading["knowledge"]
    card = (out / "MODEL.md").read_text()
    assert f"cmt `{digests['cmt'][:16]}...`" in card and "cmt/step.onnx" in card and reading["knowledge"] in card


def test_a_reexport_keeps_the_training_provenance_and_remeasures(exported, tmp_path: Path, capsys) -> None:
    """Re-exporting shipped weights (e.g. for a new card) keeps how they were trained."""
    out, again = exported["out"], tmp_path / "again"
    assert main(["export-model", "--checkpoint", str(out / "cmt"), "--speaker", str(out / "speaker"),
                 "--world", str(exported["world"]), "--out", str(again),
                 "--provenance-from", str(out / "metrics.json")]) == 0
    before = json.loads((out / "metrics.json").read_text())
    after = json.loads((again / "metrics.json").read_text())
    for key in ("commands", "commit", "cmt_run", "speaker_run"):
        assert after["provenance"][key] == before["provenance"][key], key
    assert after["provenance"]["reexport_of"]["exported_utc"] == before["provenance"]["exported_utc"]
    assert after["provenance"]["storage"]["weights_sha256"] == before["provenance"]["storage"]["weights_sha256"]
    assert after["metrics"]["navigator"]["val_unseen"]["SR"] == before["metrics"]["navigator"]["val_unseen"]["SR"]
    assert "re-exported from the weights of the card exported" in (again / "MODEL.md").read_text()
    origin = load_trainer_state(out / "speaker")["exported_from"]
    assert load_trainer_state(again / "speaker")["exported_from"] == origin  # still the training runs
    assert origin["speaker"] == str(exported["speaker"].resolve())
    assert main(["export-model", "--checkpoint", str(out / "cmt"), "--speaker", str(out / "speaker"),
                 "--world", str(exported["world"]), "--out", str(tmp_path / "bad"),
                 "--provenance-from", str(out / "cmt" / "config.json")]) != 0
    assert "config.json: not a model card's metrics.json" in capsys.readouterr().err
    assert not (tmp_path / "bad").exists()  # nothing half-written


def test_a_new_speaker_beside_the_shipped_navigator_keeps_the_navigators_provenance(exported, tmp_path: Path) -> None:
    """--provenance-from carries only the parts whose weights are unchanged: a new speaker's
    command, commit and run are its own, the navigator's stay those of the earlier card."""
    out, raw = exported["out"], tmp_path / "raw"
    assert main(["train", "--phase", "speaker", "--speaker-features", "raw_actions", "--speaker-size", "tiny",
                 "--updates", "2", "--eval-every", "2", "--eval-paths", "4", "--world", str(exported["world"]),
                 "--out", str(raw), "--no-progress"]) == 0
    command = "crossmap train --phase speaker --speaker-size tiny (test)"
    assert main(["export-model", "--checkpoint", str(out / "cmt"), "--speaker", str(raw / "speaker"),
                 "--world", str(exported["world"]), "--out", str(tmp_path / "new"), "--command", command,
                 "--commit", "abc1234", "--provenance-from", str(out / "metrics.json")]) == 0
    before = json.loads((out / "metrics.json").read_text())["provenance"]
    after = json.loads((tmp_path / "new" / "metrics.json").read_text())["provenance"]
    assert after["commands"] == [*before["commands"], command]  # the earlier card trained no speaker phase
    assert after["commit"] == before["commit"] and after["speaker_commit"] == "abc1234"
    assert after["cmt_run"] == before["cmt_run"] and after["speaker_run"]["dir"] == str(raw.resolve())
    assert after["reexport_of"]["parts"] == ["cmt"]
    assert after["storage"]["weights_sha256"]["cmt"] == before["storage"]["weights_sha256"]["cmt"]
    card = (tmp_path / "new" / "MODEL.md").read_text()
    assert "`abc1234` (speaker)" in card and "carried over for the navigator," in card


def test_a_raw_actions_speaker_pairs_with_a_new_cmt_but_an_o_a_speaker_does_not(exported, tmp_path: Path) -> None:
    """Re-exporting the shipped raw-actions speaker beside a retrained CMT is allowed (it never reads
    o_a); an o_a speaker beside a CMT it did not learn from is refused."""
    other, raw = tmp_path / "other", tmp_path / "raw"
    assert main(["train", "--world", str(exported["world"]), "--config", "tiny", "--updates", "2", "--seed", "1",
                 "--out", str(other), "--no-progress"]) == 0
    with pytest.raises(CheckpointError, match="another CMT"):
        export_pair(other / "best", exported["speaker"], tmp_path / "refused")
    assert main(["train", "--phase", "speaker", "--speaker-features", "raw_actions", "--speaker-size", "tiny",
                 "--updates", "2", "--eval-every", "2", "--eval-paths", "4", "--world", str(exported["world"]),
                 "--out", str(raw), "--no-progress"]) == 0
    first_cmt, _ = export_pair(exported["run"] / "best", raw / "speaker", tmp_path / "first")
    cmt_out, speaker_out = export_pair(other / "best", tmp_path / "first" / "speaker", tmp_path / "second")
    assert load_trainer_state(speaker_out)["cmt_sha256"] == weights_digest(cmt_out) != weights_digest(first_cmt)


def test_a_changed_minilm_table_is_refused(exported, tmp_path: Path) -> None:
    import shutil

    copy = tmp_path / "cmt"
    shutil.copytree(exported["out"] / "cmt", copy)
    meta = json.loads((copy / "config.json").read_text())
    meta["storage"]["rebuilt"]["words.word.weight"]["sha256"] = "0" * 64
    (copy / "config.json").write_text(json.dumps(meta))
    with pytest.raises(StoredWeightsError, match="another MiniLM word table"):
        load_model(copy)


def test_shipped_lookup_and_describe_without_a_checkpoint(exported, monkeypatch, tmp_path: Path, capsys) -> None:
    monkeypatch.setenv(ENV_VAR, str(tmp_path / "none"))
    with pytest.raises(ShippedModelMissing, match="crossmap export-model"):
        default_checkpoint()
    monkeypatch.setenv(ENV_VAR, str(exported["out"]))
    assert default_checkpoint() == exported["out"] / "cmt" and default_speaker() == exported["out"] / "speaker"
    episode = World.load(exported["world"]).split("val_unseen")[0]
    assert main(["describe", "--world", str(exported["world"]), "--path-id", str(episode.path_id)]) == 0
    printed = json.loads(capsys.readouterr().out)
    assert printed["path"] == list(episode.path) and printed["heading"] == pytest.approx(episode.heading)


def test_demo_draws_the_house_plans_and_states_its_rule(exported, tmp_path: Path) -> None:
    world = World.load(exported["world"])
    episodes = demo._pick_episodes(world, 5)
    assert len({ep.scan for ep in episodes}) == len(episodes)
    runs = [{"episode": ep, "path": list(ep.path[:2]) if i else list(ep.path), "success": not i,
             "error": 0.0 if not i else 4.0, "length": ep.distance} for i, ep in enumerate(episodes)]
    png = demo._draw(exported["world"], world, runs, tmp_path / "demo.png")
    assert png.stat().st_size > 20_000
    line = demo._overall(runs)
    assert f"1/{len(runs)} reached the goal" in line and "SPL" in line
