"""The DBT ablations of the paper's Tables 2-3 (type1, type2, BT-only, full DBT) x seeds, resumably.

  .venv/bin/python bench/run_ablations.py run [--seeds 0 1 2] [--deadline 15:50]   # background: nohup
  .venv/bin/python bench/run_ablations.py aggregate [--speaker-runs DIR ...]        # -> docs/RESULTS_DBT.md

`run` launches one `crossmap train --phase dbt --resume` per (variant, seed) into
artifacts/ablations/<variant>_s<seed>/ (log in run.log there), never while two training
processes (anyone's `crossmap train`) are running on the machine, and skips finished runs, so
running it again continues where it stopped. With --deadline (UTC HH:MM) a run gets only the
minutes left (it checkpoints and stops; rerun later to finish it). `aggregate` turns every
results.json into mean and std tables; a hand-written discussion below the DISCUSSION marker of
the existing document is kept.
"""

from __future__ import annotations

import argparse
import csv
import datetime as dt
import json
import os
import shutil
import statistics
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
VARIANTS = ("type1", "type2", "bt", "dbt")
NAMES = {"type1": "CMT-type1 (no DBT, no path masking)", "type2": "CMT-type2 (no DBT)",
         "bt": "BT-only (separate speaker, one augmentation)", "dbt": "full CMT (DBT)"}
SPLITS = ("val_seen", "val_unseen")
NAV_METRICS = ("SR", "SPL", "NE", "OSR")
TEXT_METRICS = (("BLEU-4", "BLEU-4", 100), ("CIDEr", "CIDEr", 1), ("ROUGE-L", "ROUGE-L", 100),
                ("SPICE_approx_100", "SPICE-approx", 1))
MARKER = "<!-- DISCUSSION: text below this line is kept by `run_ablations.py aggregate` -->"
MAX_TRAINING = 2
JEMALLOC = "/usr/lib/x86_64-linux-gnu/libjemalloc.so.2"


def training_processes() -> int:
    """`crossmap train` processes of anyone on this machine (torchrun workers included)."""
    out = subprocess.run(["ps", "-eo", "args"], capture_output=True, text=True, check=True).stdout
    return sum(1 for line in out.splitlines()
               if ("crossmap train" in line or "-m crossmap_ros.commands.train" in line) and "grep" not in line)


def _minutes_left(deadline: str | None) -> float | None:
    if deadline is None:
        return None
    now = dt.datetime.now(dt.timezone.utc)
    hour, minute = (int(x) for x in deadline.split(":"))
    end = now.replace(hour=hour, minute=minute, second=0, microsecond=0)
    return (end - now).total_seconds() / 60.0


def launch(variant: str, seed: int, args: argparse.Namespace, minutes: float | None) -> subprocess.Popen:
    out = args.out / f"{variant}_s{seed}"
    out.mkdir(parents=True, exist_ok=True)
    crossmap = shutil.which("crossmap") or str(Path(sys.executable).with_name("crossmap"))
    cmd = [crossmap, "train", "--phase", "dbt", "--dbt-config", args.config, "--variant", variant,
           "--seed", str(seed), "--world", str(args.world), "--out", str(out), "--resume", "--no-progress"]
    if minutes is not None:
        cmd += ["--max-minutes", f"{minutes:.1f}"]
    env = {**os.environ, "OMP_NUM_THREADS": "1", "HF_HUB_OFFLINE": "1"}
    if Path(JEMALLOC).is_file():  # the allocator the main runs use: steadier on this CPU
        env["LD_PRELOAD"] = JEMALLOC
    log = (out / "run.log").open("a")
    log.write(f"\n# {dt.datetime.now(dt.timezone.utc):%H:%M:%S} {' '.join(cmd)}\n")
    log.flush()
    return subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, cwd=REPO, env=env)


def run_all(args: argparse.Namespace) -> int:
    """Seeds outer, variants inner: a partial sweep still compares every variant on some seeds."""
    todo = [(v, s) for s in args.seeds for v in args.variants
            if not (args.out / f"{v}_s{s}" / "results.json").is_file()]
    running: dict[tuple[str, int], subprocess.Popen] = {}
    while todo or running:
        for key, proc in list(running.items()):
            if proc.poll() is not None:
                print(f"{time.strftime('%H:%M:%S')} {key[0]} seed {key[1]} exited {proc.returncode}", flush=True)
                del running[key]
        left = _minutes_left(args.deadline)
        if left is not None and left < args.min_minutes:
            todo = []  # too late to start anything that could finish
        while todo and len(running) < args.parallel and training_processes() < MAX_TRAINING:
            key = todo.pop(0)
            running[key] = launch(*key, args, None if left is None else left - 3.0)
            print(f"{time.strftime('%H:%M:%S')} started {key[0]} seed {key[1]}", flush=True)
            time.sleep(2)
        time.sleep(10)
    aggregate(args)
    return 0


# ----- aggregation ------------------------------------------------------------------------------
def _stat(values: list[float], scale: float = 1.0, digits: int = 2) -> str:
    if not values:
        return "-"
    mean = statistics.fmean(values) * scale
    std = statistics.stdev(values) * scale if len(values) > 1 else 0.0
    return f"{mean:.{digits}f} ± {std:.{digits}f}"


def _load(out: Path) -> dict[str, list[dict]]:
    runs: dict[str, list[dict]] = {v: [] for v in VARIANTS}
    for path in sorted(out.glob("*_s*/results.json")):
        result = json.loads(path.read_text())
        with (path.parent / "epochs.csv").open() as f:
            result["epochs"] = list(csv.DictReader(f))
        runs[result["variant"]].append(result)
    return runs


def _nav_table(runs: dict[str, list[dict]]) -> list[str]:
    head = "| variant | seeds | " + " | ".join(f"{s} {m}" for s in SPLITS for m in NAV_METRICS) + " |"
    lines = [head, "|" + "---|" * (2 + len(SPLITS) * len(NAV_METRICS))]
    for v in VARIANTS:
        cells = []
        for split in SPLITS:
            for m in NAV_METRICS:
                vals = [r["navigation"][split][m] for r in runs[v]]
                cells.append(_stat(vals, 1.0, 2 if m == "NE" else 3))
        lines.append(f"| {NAMES[v]} | {len(runs[v])} | " + " | ".join(cells) + " |")
    return lines


def _text_table(runs: dict[str, list[dict]]) -> list[str]:
    head = ("| speaker | seeds | speaker updates | "
            + " | ".join(f"{s} {name}" for s in SPLITS for _, name, _ in TEXT_METRICS) + " |")
    lines = [head, "|" + "---|" * (3 + len(SPLITS) * len(TEXT_METRICS))]
    for v, name in (("dbt", "CMS (o_a of the CMT, DBT)"), ("bt", "separate speaker (raw path, GT only)")):
        cells = [_stat([r["speaker"][s][key] for r in runs[v]], scale, 2)
                 for s in SPLITS for key, _, scale in TEXT_METRICS]
        updates = _stat([r.get("speaker_updates", 0) for r in runs[v]], 1.0, 0)
        lines.append(f"| {name} | {len(runs[v])} | {updates} | " + " | ".join(cells) + " |")
    return lines


def _command_of(run_dir: Path) -> str:
    """The commands that trained a run (its command.txt, written by scripts/train_in_background.sh)."""
    path = run_dir / "command.txt"
    lines = [line for line in path.read_text().split("\n") if line.strip()] if path.is_file() else []
    return "\n".join(lines) or f"# {run_dir}: no command.txt"


def _speaker_alone_table(run_dirs: list[Path]) -> list[str]:
    """Speakers trained alone for a fixed CMT (`crossmap train --phase speaker`), one row per run."""
    head = ("| run | features | updates (best at) | minutes | "
            + " | ".join(f"{s} {name}" for s in SPLITS for _, name, _ in TEXT_METRICS) + " |")
    lines = [head, "|" + "---|" * (4 + len(SPLITS) * len(TEXT_METRICS))]
    for run_dir in run_dirs:
        result = json.loads((run_dir / "results.json").read_text())
        cells = [f"{result['speaker'][s][key] * scale:.2f}" for s in SPLITS for key, _, scale in TEXT_METRICS]
        lines.append(f"| {run_dir.name} | {result['features']} | {result['updates']} ({result['best_update']}) | "
                     f"{result['train_seconds'] / 60:.1f} | " + " | ".join(cells) + " |")
    return lines


def _epoch_table(runs: dict[str, list[dict]]) -> list[str]:
    lines = ["| seed | epoch | GT paths described | passed SPICE >= lambda | aug labeled | "
             "CMS val_seen SPICE | CMS val_unseen SPICE | aug next epoch | CMT val_seen SR | CMT val_unseen SR |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for r in runs["dbt"]:
        for e in r["epochs"]:
            lines.append(f"| {r['seed']} | {e['epoch']} | {e['gt_generated'] or '-'} | {e['gt_passed'] or '-'} | "
                         f"{e['aug_labeled'] or '-'} | {e['cms_val_seen_SPICE']} | {e['cms_val_unseen_SPICE']} | "
                         f"{'yes' if e['aug_enabled_next'] == '1' else 'no'} | {e['cmt_val_seen_SR']} | "
                         f"{e['cmt_val_unseen_SR']} |")
    return lines


def _ordering(runs: dict[str, list[dict]]) -> list[str]:
    """Measured mean val_unseen SR differences for the paper's orderings (facts, no verdict text)."""
    def sr(v: str) -> list[float]:
        return [r["navigation"]["val_unseen"]["SR"] for r in runs[v]]

    lines = []
    for a, b in (("dbt", "type2"), ("type2", "type1"), ("dbt", "bt")):
        if sr(a) and sr(b):
            diff = statistics.fmean(sr(a)) - statistics.fmean(sr(b))
            holds = "holds" if diff > 0 else "does not hold"
            lines.append(f"- {NAMES[a]} vs {NAMES[b]}: val_unseen SR difference {diff:+.3f} "
                         f"(paper: > 0) -> {holds} on the means")
    return lines


def aggregate(args: argparse.Namespace) -> int:
    runs = _load(args.out)
    any_run = next((r for rs in runs.values() for r in rs), None)
    config = json.loads((args.out / f"{any_run['variant']}_s{any_run['seed']}" / "run.json").read_text()) if any_run else {}
    dbt_cfg = config.get("dbt_config", {})
    seconds = {v: _stat([r["train_seconds"] + r["speaker_seconds"] for r in runs[v]], 1 / 60, 1) for v in VARIANTS}
    total_minutes = sum(r["train_seconds"] + r["speaker_seconds"] for rs in runs.values() for r in rs) / 60
    doc = [
        "# DBT ablations on the embedded world (Tables 2-3 of the paper, CPU-sized)",
        "",
        "Generated by `bench/run_ablations.py aggregate` from artifacts/ablations/*/results.json.",
        f"Reproduce (2 CPU cores, two runs at a time: these runs trained {total_minutes:.0f} minutes in all, "
        "plus evaluation):",
        "",
        "```",
        f".venv/bin/python bench/run_ablations.py run --seeds {' '.join(map(str, args.seeds))} --config {args.config}",
        ".venv/bin/python bench/run_ablations.py aggregate"
        + "".join(f" --speaker-runs {d}" if i == 0 else f" {d}" for i, d in enumerate(args.speaker_runs)),
        "# one run: crossmap train --phase dbt --dbt-config ablation --variant dbt --seed 0 "
        "--world artifacts/world --out artifacts/ablations/dbt_s0",
        *(_command_of(d) for d in args.speaker_runs),
        "```",
        "",
        "Same budget for every variant: "
        f"{dbt_cfg.get('pretrain_updates')} pre-training + {dbt_cfg.get('epochs')} x "
        f"{dbt_cfg.get('epoch_updates')} fine-tuning CMT updates of {dbt_cfg.get('batch_size')} episodes "
        f"(CMT d={config.get('cmt_config', {}).get('hidden')}, {dbt_cfg.get('model_size')} preset); "
        f"fine-tuning rollouts follow the teacher with probability {dbt_cfg.get('finetune_teacher_mix', 0.0)} "
        f"(DAgger) and add the teacher-forcing loss at weight {dbt_cfg.get('finetune_teacher_weight', 0.0)}; "
        f"max {dbt_cfg.get('max_steps')} steps, lambda = {dbt_cfg.get('lam')} on 0..100. "
        f"Scores are on fixed subsets ({dbt_cfg.get('final_episodes')} instructions per split for navigation, "
        f"{dbt_cfg.get('final_paths')} paths per split for the speakers, greedy decoding), the same for all runs; "
        "mean ± sample std over seeds. SPICE-approx is `eval.spice_approx`, a SPICE-style scene-graph "
        "tuple F-score, NOT official SPICE.",
        "",
        "## Navigation (Table 2)",
        "",
        *_nav_table(runs),
        "",
        "Training minutes per run (CMT loop + separate speaker): "
        + ", ".join(f"{v} {seconds[v]}" for v in VARIANTS) + ".",
        "",
        "Paper orderings, measured:",
        "",
        *_ordering(runs),
        "",
        "## Speaker (Table 3): CMS vs a separately trained speaker",
        "",
        "BLEU-4 and ROUGE-L x 100, CIDEr as pycocoevalcap (0..10), SPICE-approx on 0..100.",
        "",
        *_text_table(runs),
        "",
        "## DBT per epoch (epoch 0 = end of mutual pre-training)",
        "",
        *_epoch_table(runs),
        "",
    ]
    if args.speaker_runs:
        paths = json.loads((args.speaker_runs[0] / "run.json").read_text())["speaker_config"]["final_paths"]
        doc += [
            "## Speakers alone for a trained CMT",
            "",
            "`crossmap train --phase speaker` (train/speaker/run.py): the navigator is frozen, only the speaker "
            "trains on ground-truth train paths; the best checkpoint by mean val SPICE-approx is scored on "
            f"{paths} fixed paths per split (greedy). Runs: " + ", ".join(f"`{d}`" for d in args.speaker_runs) + ".",
            "",
            *_speaker_alone_table(args.speaker_runs),
            "",
        ]
    path = args.doc
    kept = ""
    if path.is_file() and MARKER in path.read_text():
        kept = path.read_text().split(MARKER, 1)[1]
    path.write_text("\n".join(doc) + "\n" + MARKER + (kept or "\n"))
    print(f"wrote {path}")
    return 0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("action", choices=("run", "aggregate"))
    parser.add_argument("--world", type=Path, default=REPO / "artifacts" / "world")
    parser.add_argument("--out", type=Path, default=REPO / "artifacts" / "ablations")
    parser.add_argument("--doc", type=Path, default=REPO / "docs" / "RESULTS_DBT.md")
    parser.add_argument("--config", default="ablation", help="DBT preset of every run")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=VARIANTS)
    parser.add_argument("--parallel", type=int, default=2, help="runs of this sweep at once (<= 2)")
    parser.add_argument("--deadline", help="UTC HH:MM: runs get only the minutes left")
    parser.add_argument("--speaker-runs", type=Path, nargs="*", default=[],
                        help="aggregate: also tabulate these `crossmap train --phase speaker` run folders")
    parser.add_argument("--min-minutes", type=float, default=6.0,
                        help="do not start a run with fewer minutes than this before --deadline")
    args = parser.parse_args()
    if not (args.world / "world.json").is_file() and args.action == "run":
        raise SystemExit(f"no world at {args.world}: crossmap world make --out {args.world}")
    return run_all(args) if args.action == "run" else aggregate(args)


if __name__ == "__main__":
    sys.exit(main())
