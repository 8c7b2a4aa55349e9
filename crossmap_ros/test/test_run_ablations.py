"""bench/run_ablations.py: the sweep's run names and commands, and `aggregate` on synthetic run
folders (no training): per-fraction tables with their commands, the lambda table, the plot, the
provenance of the code, legacy folders and the kept discussion."""

from __future__ import annotations

import csv
import importlib.util
import json
import os
import statistics
import sys
from pathlib import Path

import pytest
from scipy import stats

BENCH = Path(__file__).resolve().parents[2] / "bench" / "run_ablations.py"
_spec = importlib.util.spec_from_file_location("run_ablations", BENCH)
ablations = sys.modules["run_ablations"] = importlib.util.module_from_spec(_spec)  # dataclasses look it up
_spec.loader.exec_module(ablations)

EPOCH_FIELDS = ("epoch", "update", "gt_generated", "gt_passed", "gt_spice_mean", "aug_labeled",
                "aug_enabled_next", "cms_val_seen_SPICE", "cms_val_unseen_SPICE", "cms_val_seen_BLEU4",
                "cms_val_unseen_BLEU4", "cmt_val_seen_SR", "cmt_val_unseen_SR", "train_seconds")


def _sr(variant: str, fraction: float, lam: float, seed: int) -> float:
    return round(0.1 * ablations.ALL_VARIANTS.index(variant) + 0.2 * fraction + 0.001 * lam + 0.01 * seed, 4)


def _write_run(folder: Path, variant: str, seed: int, fraction: float | None, lam: float = 20.0,
               passed: int = 5, share: float | None = None) -> None:
    """A finished run folder as DBTRun writes it (fraction None: a run.json from before the field)."""
    folder.mkdir(parents=True)
    recipe = ablations.DBT_RECIPES.get(variant, ablations.DBT_RECIPES["dbt"])
    config = {"lam": lam, "pretrain_updates": 250, "epochs": 2, "epoch_updates": 40, "batch_size": 24,
              "mutual": recipe.mutual, "speaker_gt_paths": recipe.gt_paths, "speaker_masks": recipe.masks}
    if fraction is not None:
        config["human_fraction"] = fraction
    if share is not None:
        config["synthetic_share"] = share
    (folder / "run.json").write_text(json.dumps({"dbt_config": config, "cmt_config": {"hidden": 128}}))
    sr = _sr(variant, fraction or 1.0, lam, seed)
    nav = {s: {"SR": sr, "SPL": sr / 2, "NE": 7.0, "OSR": 0.5} for s in ablations.SPLITS}
    text = {s: {"BLEU-4": 0.2, "CIDEr": 0.1, "ROUGE-L": 0.4, "SPICE_approx_100": 20.0} for s in ablations.SPLITS}
    result = {"variant": "dbt" if variant in ablations.DBT_RECIPES else variant, "seed": seed, "updates": 330, "train_seconds": 600.0, "speaker_seconds": 60.0,
              "speaker_updates": 330 if variant != "type1" and variant != "type2" else 0, "navigation": nav,
              "speaker": text if variant not in ("type1", "type2") else {},
              "human_data": {"fraction": fraction or 1.0, "kept_paths": 10, "kept_instructions": 30,
                             "train_paths": 100, "train_instructions": 300, "unlabeled_paths": 90}}
    (folder / "results.json").write_text(json.dumps(result))
    with (folder / "epochs.csv").open("w", newline="") as f:
        writer = csv.DictWriter(f, EPOCH_FIELDS)
        writer.writeheader()
        for epoch in range(3):
            writer.writerow({k: "" for k in EPOCH_FIELDS} | {
                "epoch": epoch, "aug_enabled_next": 1, "cmt_val_seen_SR": "0.2", "cmt_val_unseen_SR": "0.2",
                **({"gt_generated": 64, "gt_passed": passed, "aug_labeled": 128} if epoch else {})})


def _args(tmp_path: Path, *extra: str) -> object:
    return ablations.parse_args(["aggregate", "--out", str(tmp_path / "ablations"), "--records",
                                 str(tmp_path / "records"), "--doc", str(tmp_path / "docs" / "RESULTS_DBT.md"), *extra])


def _sweep(tmp_path: Path, args: object) -> None:
    """Every run of the sweep finished, each folder with the command.txt a launch writes."""
    for key in ablations.sweep(args):
        cmd = ablations.train_command(key, args)
        out = Path(cmd[cmd.index("--out") + 1])
        _write_run(out, key.variant, key.seed, key.fraction, key.lam, passed=60 if key.lam == 0 else 20)
        ablations.record_launch(out, cmd)


def test_sweep_names_and_commands(tmp_path: Path) -> None:
    args = _args(tmp_path, "--seeds", "0", "1", "--fractions", "0.1", "0.25", "1.0", "--lams", "0", "20", "40",
                 "--lam-fractions", "0.1")
    keys = ablations.sweep(args)
    names = [k.name(20.0) for k in keys]
    assert len(keys) == 2 * (3 * 4 + 2) and len(set(names)) == len(names)
    assert names[:6] == ["type1_f0.1_s0", "type2_f0.1_s0", "bt_f0.1_s0", "dbt_f0.1_s0", "dbt_f0.1_lam0_s0",
                         "dbt_f0.1_lam40_s0"]
    assert "dbt_f1_s1" in names and not any("lam" in n and "_f0.1_" not in n for n in names)
    cmd = ablations.train_command(ablations.RunKey(0.1, "dbt", 40.0, 1), args)
    assert cmd[cmd.index("--human-fraction") + 1] == "0.1" and cmd[cmd.index("--lam") + 1] == "40"
    assert cmd[cmd.index("--seed") + 1] == "1" and "--resume" in cmd
    full = ablations.train_command(ablations.RunKey(1.0, "type1", 20.0, 0), args)
    assert "--human-fraction" not in full and "--lam" not in full
    out = tmp_path / "one"
    out.mkdir()
    ablations.record_launch(out, cmd)
    ablations.record_launch(out, cmd)  # a resumed launch adds its commit, not a second command
    lines = (out / "command.txt").read_text().splitlines()
    assert len(lines) == 3 and [line.startswith("# commit ") for line in lines] == [False, True, True]
    assert ablations._command_of(out) == lines[0]
    assert ablations._commits_of(out)[0].removesuffix("+dirty") == ablations.code_version().removesuffix("+dirty")
    causal = _args(tmp_path, "--config", "study", "--seeds", "1", "--fractions", "0.1", "--variants", "type2",
                   ablations.GT_PATHS_CAUSAL, "--lams", "20")
    assert [ablations.run_name(k, "study") for k in ablations.sweep(causal)] == [
        "type2_f0.1_s1", "dbt_gt_causal_f0.1_s1", "dbt_gt_causal_f0.1_lam20_s1"]
    cmd = ablations.train_command(ablations.sweep(causal)[-1], causal)
    assert " ".join(cmd).endswith("--human-fraction 0.1 --lam 20 --speaker-gt-paths --speaker-masks causal")
    raw = _args(tmp_path, "--config", "study", "--seeds", "0", "--fractions", "0.1", "--variants",
                ablations.RAW_GT_PATHS_CAUSAL, "--lams", "20")
    cmd = ablations.train_command(ablations.sweep(raw)[-1], raw)
    assert " ".join(cmd).endswith("--lam 20 --frozen-o-a --speaker-gt-paths --speaker-masks causal "
                                  "--speaker-features raw_actions")
    config = {"mutual": False, "speaker_gt_paths": True, "speaker_masks": "causal", "speaker_features": "raw_actions"}
    assert ablations._variant_of({"variant": "dbt"}, config) == ablations.RAW_GT_PATHS_CAUSAL
    initial = {**config, "speaker_features": "cmt_o_a_init"}
    assert ablations._variant_of({"variant": "dbt"}, initial) == ablations.INIT_GT_PATHS_CAUSAL
    before_field = {k: v for k, v in config.items() if k != "speaker_features"}
    assert ablations._variant_of({"variant": "dbt"}, before_field) == ablations.FROZEN_GT_PATHS_CAUSAL  # read o_a
    with pytest.raises(SystemExit):
        _args(tmp_path, "--fractions", "0")
    with pytest.raises(SystemExit):
        _args(tmp_path, "--fractions", "0.5", "--lam-fractions", "0.1")


def test_aggregate_tables_plot_and_provenance(tmp_path: Path) -> None:
    args = _args(tmp_path, "--seeds", "0", "1", "--fractions", "0.1", "1.0", "--lams", "0", "--lam-fractions", "0.1")
    _sweep(tmp_path, args)
    doc_path = tmp_path / "docs" / "RESULTS_DBT.md"
    doc_path.parent.mkdir()
    doc_path.write_text(f"old tables\n{ablations.MARKER}\n{ablations.MARKER}\n\n## By hand\nkept text\n")
    assert ablations.aggregate(args) == 0
    doc = doc_path.read_text()
    assert doc.count(ablations.MARKER) == 1 and doc.endswith("## By hand\nkept text\n")
    assert "old tables" not in doc
    head = ablations.code_version()[:12]
    assert f"`{head}" in doc and "(32 runs)" not in doc and "different commits" not in doc
    assert "predate the fixes" not in doc
    for fraction in ("0.1", "1"):
        assert f"## Navigation (Table 2), human fraction {fraction} (30 of 300 human instructions" in doc
    dbt_rows = [line for line in doc.splitlines() if line.startswith("| full CMT (DBT) | 2 |")]
    assert len(dbt_rows) == 2  # one per fraction; the lambda-0 runs are not mixed in
    mean = statistics.fmean(_sr("dbt", 0.1, 20.0, s) for s in (0, 1))
    std = statistics.stdev(_sr("dbt", 0.1, 20.0, s) for s in (0, 1))
    low = next(line for line in dbt_rows if "--human-fraction 0.1" in line)
    assert f"{mean:.3f} ± {std:.3f}" in low
    assert "`for S in 0 1; do " in low and "--seed $S" in low and "dbt_f0.1_s$S --resume" in low
    assert "--lam" not in low
    # a sweep's --lams runs are rows of their own in the navigation, seed and speaker tables
    zero = statistics.fmean(_sr("dbt", 0.1, 0.0, s) for s in (0, 1))
    nav_zero = [line for line in doc.splitlines() if line.startswith("| full CMT (DBT) at lambda 0 | 2 |")]
    assert len(nav_zero) == 1 and f"{zero:.3f} ± " in nav_zero[0] and "--lam 0" in nav_zero[0]
    assert any(line.startswith("| full CMT (DBT) at lambda 0 | ") and line.endswith(f"| {zero:.3f} ± 0.007 |")
               for line in doc.splitlines())
    assert sum(line.startswith("| CMS (o_a of the CMT, DBT) at lambda 0 | 2 |") for line in doc.splitlines()) == 1
    at_zero = (statistics.fmean(_sr("dbt", 0.1, 0.0, s) for s in (0, 1))
               - statistics.fmean(_sr("type2", 0.1, 20.0, s) for s in (0, 1)))
    assert (f"- full CMT (DBT) at lambda 0 vs CMT-type2 (no DBT): val_unseen SR difference {at_zero:+.3f} "
            "(paper: > 0) -> holds on the means (seeds 2 / 2, mean ± std ") in doc  # DBT at every lambda it ran
    welch = stats.ttest_ind([_sr("dbt", 0.1, 0.0, s) for s in (0, 1)], [_sr("type2", 0.1, 20.0, s) for s in (0, 1)],
                            equal_var=False)
    assert f"; Welch's t {welch.statistic:.2f}, p {welch.pvalue:.3f})" in doc
    lam_rows = [line for line in doc.splitlines() if line.startswith("| mutual | 0.1 | 0 | 2 |")]
    assert len(lam_rows) == 1 and "| 128 ± 0 | 120 ± 0 | 0.94 |" in lam_rows[0] and "--lam 0" in lam_rows[0]
    assert any(line.startswith("| mutual | 0.1 | 20 | 2 | 128 ± 0 | 40 ± 0 | 0.31 |") for line in doc.splitlines())
    plot = tmp_path / "docs" / "RESULTS_DBT_sr_vs_fraction.png"
    assert plot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and f"]({plot.name})" in doc
    assert "## How to run the study" in doc
    assert ("run --config ablation --seeds 0 1 2 --fractions 0.1 0.25 1.0 --lams 0 20 40 --deadline HH:MM"
            in doc)  # the whole study, whatever this aggregation's arguments
    assert "54 runs (4 variants x 3 fractions x 3 seeds, plus dbt at lambda 0 40" in doc
    assert "about 9.9 CPU-hours of training, 5.0 h wall" in doc  # 54 runs x 11 minutes


def test_legacy_folders_aggregate_and_old_code_is_flagged(tmp_path: Path) -> None:
    """<variant>_s<seed>/ folders of before the sweep (no human_fraction, no command.txt) count as
    fraction 1; one that a new run replaces is superseded; runs older than issue 12's fixes bring
    its warning back."""
    args = _args(tmp_path, "--seeds", "0", "--fractions", "1.0")
    _sweep(tmp_path, args)
    root = tmp_path / "ablations"
    _write_run(root / "type1_s5", "type1", 5, None)
    _write_run(root / "dbt_s0", "dbt", 0, None)
    for name in ("type1_s5", "dbt_s0"):
        os.utime(root / name / "results.json", (1.6e9, 1.6e9))  # 2020: before the fixes
    ablations.archive(args)
    runs, superseded = ablations.load_runs(args)
    assert superseded == [args.records / "dbt_s0"]
    assert sorted(r.folder.name for r in runs if r.key.variant in ("dbt", "type1")) == [
        "dbt_f1_s0", "type1_f1_s0", "type1_s5"]
    speaker = tmp_path / "speaker_raw"  # a `crossmap train --phase speaker` run, launched by hand
    speaker.mkdir()
    (speaker / "run.json").write_text(json.dumps({"speaker_config": {"final_paths": 200}}))
    text = {s: {"BLEU-4": 0.3, "CIDEr": 0.5, "ROUGE-L": 0.47, "SPICE_approx_100": 30.0} for s in ablations.SPLITS}
    (speaker / "results.json").write_text(json.dumps({"features": "raw_actions", "updates": 500, "best_update": 450,
                                                      "train_seconds": 900.0, "speaker": text}))
    (speaker / "command.txt").write_text(".venv/bin/crossmap train --phase speaker --out speaker_raw\n")
    args.speaker_runs = [speaker]
    ablations.aggregate(args)
    doc = (tmp_path / "docs" / "RESULTS_DBT.md").read_text()
    assert "| speaker_raw | raw_actions | 500 (450) | 15.0 | 30.00 |" in doc
    assert ".venv/bin/crossmap train --phase speaker --out speaker_raw\n" in doc
    assert "| CMT-type1 (no DBT, no path masking) | 2 |" in doc
    assert "no commit recorded (1 run: type1_s5)" in doc and "different commits" in doc
    assert "Rows with the runs type1_s5 predate the fixes of issue 12" in doc
    assert "Superseded by a newer run" in doc and "`dbt_s0`" in doc
    legacy = next(line for line in doc.splitlines() if line.startswith("| CMT-type1"))
    assert "`for S in 0; do " in legacy and "type1_f1_s$S --resume" in legacy
    assert "`for S in 5; do " in legacy and "type1_s$S --resume" in legacy  # what the script launched for it


def test_frozen_variant_and_records_outlive_the_run_folders(tmp_path: Path) -> None:
    """dbt_frozen launches dbt with --frozen-o-a and gets rows of its own (not mixed into dbt's);
    aggregate keeps each run's record files under --records, and rebuilds the same tables from
    them alone once the run folders (checkpoints and all) are gone."""
    args = _args(tmp_path, "--seeds", "0", "1", "--fractions", "0.25", "--variants", "type2", "dbt", "dbt_frozen",
                 "dbt_gt", "dbt_gt_causal")
    _sweep(tmp_path, args)
    names = [k.name(20.0) for k in ablations.sweep(args)]
    assert names[:3] == ["type2_f0.25_s0", "dbt_f0.25_s0", "dbt_frozen_f0.25_s0"]
    cmd = ablations.train_command(ablations.RunKey(0.25, "dbt_frozen", 20.0, 1), args)
    assert cmd[cmd.index("--variant") + 1] == "dbt" and cmd[-2:] == ["--frozen-o-a", "--no-speaker-gt-paths"]
    paper = ablations.train_command(ablations.RunKey(0.25, "dbt", 20.0, 1), args)
    assert "--frozen-o-a" not in paper and paper[-1] == "--no-speaker-gt-paths"  # whatever the CLI's default
    gt = ablations.train_command(ablations.RunKey(0.25, "dbt_gt", 20.0, 1), args)
    assert gt[gt.index("--variant") + 1] == "dbt" and gt[-1] == "--speaker-gt-paths" and "--frozen-o-a" not in gt
    assert "--speaker-masks" not in gt
    causal = ablations.train_command(ablations.RunKey(0.25, "dbt_gt_causal", 20.0, 1), args)
    assert causal[-3:] == ["--speaker-gt-paths", "--speaker-masks", "causal"]
    doc_path = tmp_path / "docs" / "RESULTS_DBT.md"
    ablations.aggregate(args)
    doc = doc_path.read_text()
    frozen = [line for line in doc.splitlines() if line.startswith("| DBT, o_a frozen (no mutual training) | 2 |")]
    mean = statistics.fmean(_sr("dbt_frozen", 0.25, 20.0, s) for s in (0, 1))
    assert len(frozen) == 1 and f"{mean:.3f} ± " in frozen[0] and "--frozen-o-a" in frozen[0]
    assert any(line.startswith("| full CMT (DBT) | 2 |") and "--frozen-o-a" not in line for line in doc.splitlines())
    assert "DBT, o_a frozen (no mutual training) vs CMT-type2 (no DBT): val_unseen SR difference +0.300" in doc
    assert "- full CMT (DBT) vs DBT, o_a frozen (no mutual training): val_unseen SR difference -0.100 (paper: > 0)" in doc
    assert "| CMS on a frozen o_a (DBT, no mutual training) | 2 |" in doc
    assert "| CMS also on reference paths in fine-tuning (DBT) | 2 |" in doc
    assert "| CMS also on reference paths, causal masks only (DBT) | 2 |" in doc  # its own row, not dbt_gt's
    assert any(line.startswith("| DBT, CMS also on reference paths | 2 |") and "--speaker-gt-paths" in line
               for line in doc.splitlines())
    assert sum(line.startswith("| mutual, CMS + reference paths | 0.25 |") for line in doc.splitlines()) == 6 + 1
    assert sum(line.startswith("| frozen | 0.25 | 20 |") for line in doc.splitlines()) == 2 * 3 + 1  # seeds x epochs, lambda row
    # the lambda table: a row per DBT recipe, never the recipes' seeds pooled
    assert "| frozen | 0.25 | 20 | 2 |" in doc and "| mutual | 0.25 | 20 | 2 |" in doc and "| 20 | 4 |" not in doc
    per_seed = next(line for line in doc.splitlines() if line.startswith("| DBT, o_a frozen (no mutual training) | 0."))
    assert per_seed == (f"| DBT, o_a frozen (no mutual training) | {_sr('dbt_frozen', 0.25, 20.0, 0):.3f} | "
                        f"{_sr('dbt_frozen', 0.25, 20.0, 1):.3f} | {mean:.3f} ± 0.007 |")
    records = sorted(p.name for p in (tmp_path / "records").iterdir())
    assert records == sorted(names)
    assert {p.name for p in (tmp_path / "records" / "dbt_frozen_f0.25_s1").iterdir()} == {
        "results.json", "run.json", "epochs.csv", "command.txt"}
    for folder in (tmp_path / "ablations").iterdir():
        for f in folder.iterdir():
            f.unlink()
        folder.rmdir()
    ablations.aggregate(args)
    assert doc_path.read_text() == doc
    both = tmp_path / "records" / "dbt_f0.25_s9"
    _write_run(both, "dbt_frozen", 9, 0.25)
    config = json.loads((both / "run.json").read_text())
    config["dbt_config"]["speaker_gt_paths"] = True
    (both / "run.json").write_text(json.dumps(config))
    assert [r.key.variant for r in ablations.load_runs(args)[0] if r.key.seed == 9] == [ablations.FROZEN_GT_PATHS]


def _history_pairs() -> tuple[tuple[str, str], tuple[str, str]] | None:
    """Two commits of this repository with the same package tree and two with different ones."""
    log = ablations.subprocess.run(["git", "-C", str(ablations.REPO), "log", "--format=%H", "-n", "200"],
                                   capture_output=True, text=True).stdout.split()
    trees = [ablations.package_tree([c]) for c in log]
    same = next(((a, b) for a, b, ta, tb in zip(log, log[1:], trees, trees[1:]) if ta and ta == tb), None)
    other = next(((a, b) for a, b, ta, tb in zip(log, log[1:], trees, trees[1:]) if ta and tb and ta != tb), None)
    return (same, other) if same and other else None


def test_commits_that_share_the_package_code_are_one_recipe(tmp_path: Path) -> None:
    pairs = _history_pairs()
    if pairs is None:
        pytest.skip("needs a git history with a docs-only commit and a code commit (a shallow clone has none)")
    args = _args(tmp_path, "--seeds", "0", "1", "--fractions", "0.1", "--variants", "type1")
    for (first, second), verdict in zip(pairs, ("same package code", "different commits")):
        _sweep(tmp_path, args)
        for folder, commit in zip(sorted((tmp_path / "ablations").iterdir()), (first, second)):
            (folder / "command.txt").write_text(f"crossmap train ...\n# commit {commit} 2026-12-15T12:00Z\n")
        ablations.aggregate(args)
        doc = (tmp_path / "docs" / "RESULTS_DBT.md").read_text()
        assert verdict in doc and ({"same package code", "different commits"} - {verdict}).pop() not in doc
        assert ablations.package_tree([first, first + "+dirty"]) is None
        for folder in (tmp_path / "ablations", tmp_path / "records"):
            ablations.shutil.rmtree(folder)


def test_shares_name_command_and_tabulate_only_the_synthetic_variants(tmp_path: Path) -> None:
    """--shares runs BT-only and DBT at each share (type1/type2 once: they train on no synthetic
    pair); a share other than the preset's is named and passed, and only the preset's share makes
    the main tables, the others the share table."""
    args = _args(tmp_path, "--seeds", "0", "--fractions", "0.1", "--shares", "0.5", "0.75")
    keys = ablations.sweep(args)
    names = [ablations.run_name(k, args.config) for k in keys]
    assert names == ["type1_f0.1_s0", "type2_f0.1_s0", "bt_f0.1_s0", "bt_f0.1_share0.75_s0", "dbt_f0.1_s0",
                     "dbt_f0.1_share0.75_s0"]
    cmd = ablations.train_command(keys[-1], args)
    assert cmd[cmd.index("--synthetic-share") + 1] == "0.75"
    assert "--synthetic-share" not in ablations.train_command(keys[-2], args)
    for key, name in zip(keys, names):
        cmd = ablations.train_command(key, args)
        _write_run(tmp_path / "ablations" / name, key.variant, key.seed, key.fraction, share=key.share)
        ablations.record_launch(tmp_path / "ablations" / name, cmd)
    _write_run(tmp_path / "ablations" / "dbt_f0.1_lam0_s0", "dbt", 0, 0.1, lam=0.0)  # another recipe, same share
    ablations.aggregate(args)
    doc = (tmp_path / "docs" / "RESULTS_DBT.md").read_text()
    main, shares = doc.split("## The synthetic share")
    assert "--synthetic-share" not in main and main.count("| full CMT (DBT) | 1 |") == 1
    rows = [line for line in shares.splitlines() if line.startswith("| full CMT") or line.startswith("| BT-only")]
    assert [row.split(" | ")[2:4] for row in rows] == [["-", "0.5"], ["-", "0.75"], ["0", "0.5"], ["20", "0.5"],
                                                       ["20", "0.75"]]
    assert all(row.split(" | ")[4] == "1" for row in rows)  # one seed each: the lambdas are not pooled
    labeled = {row.split(" | ")[0]: row.split(" | ")[5] for row in rows}  # BT-only labels once, DBT each epoch
    assert labeled == {f"| {ablations.NAMES['bt']}": "128 ± 0", f"| {ablations.NAMES['dbt']}": "256 ± 0"}
    assert all("--synthetic-share 0.75" in row for row in rows if row.split(" | ")[3] == "0.75")


def test_each_preset_names_its_own_study() -> None:
    """The `study` preset's how-to runs issue 25's sweeps (10 % and 25 %, then the 100 % ceiling);
    a preset without a study writes none."""
    lines = ablations.how_to([], "study")
    commands = [line for line in lines if line.startswith("nohup ")]
    assert len(commands) == 2 and all("--config study" in c and "--records docs/dbt_study_runs" in c for c in commands)
    assert "--fractions 0.1 0.25" in commands[0] and "dbt_gt_causal dbt_gt_causal_frozen --lams 20" in commands[0]
    assert "--fractions 1.0 --variants type1 type2" in commands[1]
    assert ablations.how_to([], "tiny") == []
