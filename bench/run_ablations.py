"""The DBT ablations of the paper's Tables 2-3 (type1, type2, BT-only, full DBT) x seeds x human-data
fractions (issue 12's low-resource study) x lambda (dbt only) x synthetic share, resumably.

  .venv/bin/python bench/run_ablations.py run [--seeds 0 1 2] [--fractions 0.1 0.25 1.0] [--lams 0 20 40]
                                              [--shares 0.5 0.75] [--deadline 15:50]   # background: nohup
  .venv/bin/python bench/run_ablations.py aggregate [--speaker-runs DIR ...]   # -> docs/RESULTS_DBT.md + PNG

`run` launches one `crossmap train --phase dbt --resume` per run into
artifacts/ablations/<variant>_f<fraction>[_lam<lambda>][_share<share>]_s<seed>/ (a suffix only where it
is not the preset's; log in run.log there, the command and the git commit of each launch in
command.txt), never while two training processes (anyone's `crossmap train`) are running on the
machine, and skips finished runs, so running it again continues where it stopped. With --deadline
(UTC HH:MM) a run gets only the minutes left (it checkpoints and stops; rerun later to finish it).
`aggregate` first copies each finished run's record files (results.json, run.json, the CSVs,
command.txt: a few KB) to docs/dbt_runs/<run>/, which is kept in git, so the tables survive a
machine whose artifacts/ is gone. It turns every record there (the older <variant>_s<seed>/
folders too: fraction 1, the preset's lambda) into mean and std tables per fraction, a lambda
table and a plot of val_unseen SR against the fraction; a hand-written discussion below the
DISCUSSION marker of the existing document is kept. `--variants ... dbt_frozen dbt_gt dbt_gt_frozen`
adds full DBT with `--frozen-o-a`, with `--speaker-gt-paths` and with both to a sweep.
"""

from __future__ import annotations

import argparse
import csv
import datetime as dt
import json
import os
import re
import shlex
import shutil
import statistics
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

from scipy import stats

from crossmap_ros.train.dbt.config import DBT_PRESETS, DBTConfig

REPO = Path(__file__).resolve().parents[1]
VARIANTS = ("type1", "type2", "bt", "dbt")
"""The paper's four ablations: what a sweep runs unless --variants says otherwise."""
FROZEN = "dbt_frozen"
"""Full DBT with `--frozen-o-a` (the speaker's loss never reaches the CMT): issue 12 asks for both."""
GT_PATHS = "dbt_gt"
"""Full DBT with `--speaker-gt-paths` (the CMS keeps learning from reference paths in fine-tuning)."""
FROZEN_GT_PATHS = "dbt_gt_frozen"
"""Both: the o_a frozen and the CMS also on reference paths."""
GT_PATHS_CAUSAL = "dbt_gt_causal"
"""dbt_gt with a CMS trained on generation alone (`--speaker-masks causal`), as the separate
speaker is: the test of whether the alternating masks are what keeps the CMS behind it."""
FROZEN_GT_PATHS_CAUSAL = "dbt_gt_causal_frozen"
"""dbt_gt_causal with the o_a frozen: the mutual training's share of the causal CMS's recipe."""
RAW_GT_PATHS_CAUSAL = "dbt_gt_causal_raw"
"""dbt_gt_causal_frozen with a CMS on the path's raw action tokens (`--speaker-features
raw_actions`), as the separate speaker reads them: the frozen run beside it differs in o_a alone."""
INIT_GT_PATHS_CAUSAL = "dbt_gt_causal_init"
"""dbt_gt_causal_frozen with a CMS on the o_a of the CMT as seeded, never trained
(`--speaker-features cmt_o_a_init`): o_a that never moves under the CMS, against the frozen run's."""


@dataclass(frozen=True)
class DBTRecipe:
    """One DBT variant: the switches its command names and the labels of its table rows."""

    mutual: bool
    """the speaker's loss reaches the CMT's o_a (else `--frozen-o-a`)"""
    gt_paths: bool
    """`--speaker-gt-paths`: the CMS also learns from reference paths in fine-tuning"""
    masks: str
    """`--speaker-masks`: alternating (the paper's) or causal"""
    name: str
    """navigation tables"""
    speaker: str
    """speaker table"""
    cms: str
    """per-epoch and lambda tables: how its CMS trains"""
    features: str = "cmt_o_a"
    """`--speaker-features`: what the CMS reads, o_a (the paper's), raw_actions or cmt_o_a_init"""

    @property
    def switches(self) -> tuple[bool, bool, str, str]:
        return self.mutual, self.gt_paths, self.masks, self.features

    @property
    def flags(self) -> list[str]:
        """The `crossmap train` flags that select this recipe's CMS (every switch named or at its default)."""
        return (([] if self.mutual else ["--frozen-o-a"])
                + ["--speaker-gt-paths" if self.gt_paths else "--no-speaker-gt-paths"]
                + ([] if self.masks == "alternating" else ["--speaker-masks", self.masks])
                + ([] if self.features == "cmt_o_a" else ["--speaker-features", self.features]))


DBT_RECIPES = {
    "dbt": DBTRecipe(True, False, "alternating", "full CMT (DBT)", "CMS (o_a of the CMT, DBT)", "mutual"),
    FROZEN: DBTRecipe(False, False, "alternating", "DBT, o_a frozen (no mutual training)",
                      "CMS on a frozen o_a (DBT, no mutual training)", "frozen"),
    GT_PATHS: DBTRecipe(True, True, "alternating", "DBT, CMS also on reference paths",
                        "CMS also on reference paths in fine-tuning (DBT)", "mutual, CMS + reference paths"),
    FROZEN_GT_PATHS: DBTRecipe(False, True, "alternating", "DBT, CMS also on reference paths, o_a frozen",
                               "CMS also on reference paths, on a frozen o_a (DBT)", "frozen, CMS + reference paths"),
    GT_PATHS_CAUSAL: DBTRecipe(True, True, "causal", "DBT, CMS also on reference paths, causal masks only",
                               "CMS also on reference paths, causal masks only (DBT)",
                               "mutual, CMS + reference paths, causal"),
    FROZEN_GT_PATHS_CAUSAL: DBTRecipe(False, True, "causal", "DBT, CMS also on reference paths, causal masks only, o_a frozen",
                                      "CMS also on reference paths, causal masks only, on a frozen o_a (DBT)",
                                      "frozen, CMS + reference paths, causal"),
    RAW_GT_PATHS_CAUSAL: DBTRecipe(False, True, "causal", "DBT, CMS on raw actions, also on reference paths, causal masks only",
                                   "CMS on raw actions, also on reference paths, causal masks only (DBT)",
                                   "raw actions, CMS + reference paths, causal", "raw_actions"),
    INIT_GT_PATHS_CAUSAL: DBTRecipe(False, True, "causal",
                                    "DBT, CMS on the initial CMT's o_a, also on reference paths, causal masks only",
                                    "CMS on the never-trained CMT's o_a, also on reference paths, causal masks only (DBT)",
                                    "initial o_a, CMS + reference paths, causal", "cmt_o_a_init"),
}
"""Every DBT variant of a sweep. `dbt` is the paper's text, whatever `crossmap train`'s defaults
are: its commands name every switch, so they train what they say."""
ALL_VARIANTS = (*VARIANTS, *(v for v in DBT_RECIPES if v != "dbt"))
SYNTHETIC = ("bt", *DBT_RECIPES)
"""The variants whose CMT trains on synthetic pairs: only they have a synthetic share."""
NAMES = {"type1": "CMT-type1 (no DBT, no path masking)", "type2": "CMT-type2 (no DBT)",
         "bt": "BT-only (separate speaker, one augmentation)", **{v: r.name for v, r in DBT_RECIPES.items()}}
RECORD_FILES = ("results.json", "run.json", "epochs.csv", "train.csv", "command.txt")
"""What `aggregate` reads of a run (a few KB, no checkpoints): copied to --records, kept in git."""
SPLITS = ("val_seen", "val_unseen")
NAV_METRICS = ("SR", "SPL", "NE", "OSR")
TEXT_METRICS = (("BLEU-4", "BLEU-4", 100), ("CIDEr", "CIDEr", 1), ("ROUGE-L", "ROUGE-L", 100),
                ("SPICE_approx_100", "SPICE-approx", 1))
MARKER = "<!-- DISCUSSION: text below this line is kept by `run_ablations.py aggregate` -->"
MAX_TRAINING = 2
JEMALLOC = "/usr/lib/x86_64-linux-gnu/libjemalloc.so.2"
PACKAGE = "crossmap_ros/crossmap_ros"
"""The code a run trains with (its tests, bench/ and docs/ are not part of the recipe)."""
FIXES_COMMIT = "46020fa"
"""Issue 12's DBT and path-masking fixes: runs of older code do not measure today's recipe."""
PRE_FIX_NOTE = (
    "> **{which} predate the fixes of issue 12** (commit {commit}). They were measured with a\n"
    "> human-row sampler that repeated pre-training rows in fine-tuning when synthetic pairs took part\n"
    "> of the batch (BT-only and DBT saw fewer new human instructions than type1/type2), with o_a\n"
    "> frozen (the speaker's loss never reached the CMT), with the CMS learning from 50 %-teacher\n"
    "> rollouts paired with instructions of other routes, and with path masking that gave masked\n"
    "> positions two targets, forced one mask per episode and stayed on in fine-tuning. Only type1's\n"
    "> recipe (no masking, no synthetic pairs) is unchanged; type2, BT-only and full DBT rows are not\n"
    "> results of the current code. Rerun `bench/run_ablations.py` to replace them.")
STUDY_RECORDS = ("--out", "artifacts/study", "--records", "docs/dbt_study_runs", "--doc", "docs/RESULTS_DBT_STUDY.md")
STUDIES = {
    "ablation": [("--config", "ablation", "--seeds", "0", "1", "2", "--fractions", "0.1", "0.25", "1.0",
                  "--lams", "0", "20", "40")],
    "study": [("--config", "study", "--seeds", "0", "1", "2", "--fractions", "0.1", "0.25", "--variants", "type1",
               "type2", "bt", GT_PATHS_CAUSAL, FROZEN_GT_PATHS_CAUSAL, "--lams", "20", *STUDY_RECORDS),
              ("--config", "study", "--seeds", "0", "--fractions", "1.0", "--variants", "type1", "type2",
               *STUDY_RECORDS)],
}
"""The sweeps of each preset's study. ablation: issue 12's, the four variants at three human
fractions (item 2), dbt at three lambdas (item 4). study: issue 25's, the paper's ablations at 10 %
and 25 % and the 100 % ceiling; DBT's CMS also on reference paths (the default, measured better)
and on causal masks (measured better than the paper's alternating ones: docs/RESULTS_DBT.md), at
the calibrated lambda and at 20, where its labels flow at this budget."""
COMMIT_LINE = "# commit "
"""command.txt lines that record the code of a launch (not part of the command)."""


@dataclass(frozen=True, order=True)
class RunKey:
    """One run of the sweep; `name` is its folder."""

    fraction: float
    variant: str
    lam: float
    seed: int
    share: float = 0.5
    """`--synthetic-share` (the preset's for type1 and type2, which train on no synthetic pair)."""

    def name(self, default_lam: float, default_share: float | None = None) -> str:
        lam = "" if self.lam == default_lam else f"_lam{self.lam:g}"
        share = "" if default_share is None or self.share == default_share else f"_share{self.share:g}"
        return f"{self.variant}_f{self.fraction:g}{lam}{share}_s{self.seed}"


def sweep(args: argparse.Namespace) -> list[RunKey]:
    """Seeds outer, then fractions, variants, lambdas: a partial sweep still compares every
    variant on some seeds. Lambdas other than the preset's run for the sweep's DBT variants only,
    at --lam-fractions; the --shares for the variants that train on synthetic pairs."""
    preset = DBT_PRESETS[args.config]
    default, shares = preset.lam, args.shares or [preset.synthetic_share]
    lam_fractions = args.fractions if args.lam_fractions is None else args.lam_fractions
    keys = []
    for seed in args.seeds:
        for fraction in args.fractions:
            keys += [RunKey(fraction, v, default, seed, share) for v in args.variants
                     for share in (shares if v in SYNTHETIC else [preset.synthetic_share])]
            if fraction in lam_fractions:
                keys += [RunKey(fraction, v, lam, seed, preset.synthetic_share) for v in args.variants
                         if v in DBT_RECIPES for lam in args.lams if lam != default]
    return keys


def run_name(key: RunKey, config: str) -> str:
    """The run folder of `key` in a sweep of preset `config`."""
    return key.name(DBT_PRESETS[config].lam, DBT_PRESETS[config].synthetic_share)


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


def code_version() -> str:
    """The commit the launched code is at, `+dirty` when tracked files differ from it."""
    def git(*cmd: str) -> str:
        return subprocess.run(["git", "-C", str(REPO), *cmd], capture_output=True, text=True).stdout.strip()

    dirty = git("status", "--porcelain", "--untracked-files=no", "--", "crossmap_ros", "bench")
    return (git("rev-parse", "HEAD") or "unknown") + ("+dirty" if dirty else "")


def _shown(token: str) -> str:
    """Paths inside the repository as the study's how-to writes them (relative to it)."""
    return token[len(str(REPO)) + 1:] if token.startswith(f"{REPO}/") else token


def train_command(key: RunKey, args: argparse.Namespace, out: Path | None = None) -> list[str]:
    """The `crossmap train` command of one run (without the per-launch --max-minutes), into its
    sweep folder unless `out` says otherwise."""
    crossmap = shutil.which("crossmap") or str(Path(os.path.abspath(sys.executable)).with_name("crossmap"))
    variant = "dbt" if key.variant in DBT_RECIPES else key.variant
    cmd = [crossmap, "train", "--phase", "dbt", "--dbt-config", args.config, "--variant", variant,
           "--seed", str(key.seed), "--world", str(args.world),
           "--out", str(out or args.out / run_name(key, args.config)), "--resume", "--no-progress"]
    if key.fraction != 1.0:
        cmd += ["--human-fraction", f"{key.fraction:g}"]
    if key.lam != DBT_PRESETS[args.config].lam:
        cmd += ["--lam", f"{key.lam:g}"]
    if key.share != DBT_PRESETS[args.config].synthetic_share:
        cmd += ["--synthetic-share", f"{key.share:g}"]
    if key.variant in DBT_RECIPES:
        cmd += DBT_RECIPES[key.variant].flags
    return cmd


def record_launch(out: Path, cmd: list[str]) -> None:
    """command.txt: the command (once) and, per launch, the code it ran (`# commit <sha>`)."""
    path = out / "command.txt"
    if not path.is_file():
        path.write_text(shlex.join(_shown(t) for t in cmd) + "\n")
    with path.open("a") as f:
        f.write(f"{COMMIT_LINE}{code_version()} {dt.datetime.now(dt.timezone.utc):%Y-%m-%dT%H:%MZ}\n")


def launch(key: RunKey, args: argparse.Namespace, minutes: float | None) -> subprocess.Popen:
    cmd = train_command(key, args)
    out = Path(cmd[cmd.index("--out") + 1])
    out.mkdir(parents=True, exist_ok=True)
    record_launch(out, cmd)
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
    todo = [k for k in sweep(args) if not (args.out / run_name(k, args.config) / "results.json").is_file()]
    running: dict[RunKey, subprocess.Popen] = {}
    while todo or running:
        for key, proc in list(running.items()):
            if proc.poll() is not None:
                print(f"{time.strftime('%H:%M:%S')} {run_name(key, args.config)} exited {proc.returncode}", flush=True)
                del running[key]
        left = _minutes_left(args.deadline)
        if left is not None and left < args.min_minutes:
            todo = []  # too late to start anything that could finish
        while todo and len(running) < args.parallel and training_processes() < MAX_TRAINING:
            key = todo.pop(0)
            running[key] = launch(key, args, None if left is None else left - 3.0)
            print(f"{time.strftime('%H:%M:%S')} started {run_name(key, args.config)}", flush=True)
            time.sleep(2)
        time.sleep(10)
    aggregate(args)
    return 0


# ----- aggregation ------------------------------------------------------------------------------
@dataclass
class Run:
    """One finished run folder as the tables read it."""

    key: RunKey
    folder: Path
    result: dict
    config: dict
    """run.json's dbt_config"""
    epochs: list[dict]
    command: str
    """What trained it: command.txt, else the command this script launches for its key."""
    commits: list[str] = field(default_factory=list)
    """The code of each launch (command.txt); empty when none was recorded."""

    @property
    def minutes(self) -> float:
        return (self.result["train_seconds"] + self.result.get("speaker_seconds", 0.0)) / 60

    def sr(self, split: str = "val_unseen") -> float:
        return self.result["navigation"][split]["SR"]


def _stat(values: list[float], scale: float = 1.0, digits: int = 2) -> str:
    if not values:
        return "-"
    mean = statistics.fmean(values) * scale
    std = statistics.stdev(values) * scale if len(values) > 1 else 0.0
    return f"{mean:.{digits}f} ± {std:.{digits}f}"


def _commits_of(run_dir: Path) -> list[str]:
    path = run_dir / "command.txt"
    lines = path.read_text().splitlines() if path.is_file() else []
    return [line[len(COMMIT_LINE):].split()[0] for line in lines if line.startswith(COMMIT_LINE)]


def archive(args: argparse.Namespace) -> None:
    """Copy the record files of every finished run under --out to --records/<run>/, so that the
    tables outlive the machine's artifacts/ (checkpoints stay there)."""
    for path in sorted(args.out.glob("*_s*/results.json")):
        target = args.records / path.parent.name
        target.mkdir(parents=True, exist_ok=True)
        for name in RECORD_FILES:
            if (path.parent / name).is_file():
                shutil.copy2(path.parent / name, target / name)  # keeps the mtime old runs are dated by


def _variant_of(result: dict, config: dict) -> str:
    """The sweep variant a finished run is: dbt runs by their two switches as run.json records them
    (a run.json from before a switch existed ran without it, as `DBTConfig.BEFORE_FIELD` says)."""
    if result["variant"] != "dbt":
        return result["variant"]
    recipe = (config.get("mutual", True) is not False, config.get("speaker_gt_paths", False) is True,
              config.get("speaker_masks", "alternating"), config.get("speaker_features", "cmt_o_a"))
    return next(v for v, r in DBT_RECIPES.items() if r.switches == recipe)


def load_runs(args: argparse.Namespace) -> tuple[list[Run], list[Path]]:
    """Every finished run under --records, one per key, and the folders a newer-named run of the
    same key supersedes (the <variant>_s<seed>/ folders of before the fraction sweep)."""
    found: dict[RunKey, Run] = {}
    superseded = []
    for path in sorted(args.records.glob("*_s*/results.json")):
        result = json.loads(path.read_text())
        config = json.loads((path.parent / "run.json").read_text())["dbt_config"]
        variant = _variant_of(result, config)
        share = (float(config.get("synthetic_share", DBTConfig.BEFORE_FIELD["synthetic_share"])) if variant in SYNTHETIC
                 else DBT_PRESETS[args.config].synthetic_share)
        key = RunKey(float(config.get("human_fraction", 1.0)), variant, float(config["lam"]), int(result["seed"]),
                     share)
        command = (_command_of(path.parent) if (path.parent / "command.txt").is_file()
                   else shlex.join(_shown(t) for t in train_command(key, args, path.parent)))
        with (path.parent / "epochs.csv").open() as f:
            run = Run(key, path.parent, result, config, list(csv.DictReader(f)), command, _commits_of(path.parent))
        old = found.get(key)
        if old is not None:
            newer, older = (run, old) if "_f" in run.folder.name and "_f" not in old.folder.name else (old, run)
            superseded.append(older.folder)
            run = newer
        found[key] = run
    return sorted(found.values(), key=lambda r: r.key), superseded


def _select(runs: list[Run], **fields: object) -> list[Run]:
    return [r for r in runs if all(getattr(r.key, k) == v for k, v in fields.items())]


def _seed_pattern(runs: list[Run]) -> str:
    """The command that reproduces a table row: its runs' commands with the seed as $S (one loop
    over the row's seeds; several loops when the runs' commands differ otherwise)."""
    seeds: dict[str, list[str]] = {}
    for r in runs:
        text = re.sub(rf"--seed {r.key.seed}\b", "--seed $S", r.command)
        seeds.setdefault(re.sub(rf"_s{r.key.seed}\b", "_s$S", text), []).append(str(r.key.seed))
    return " / ".join(f"`for S in {' '.join(ss)}; do {c}; done`" for c, ss in sorted(seeds.items())) or "-"


def _named(variant: str, at: float, lam: float, names: dict[str, str] = NAMES) -> str:
    """A row's label: a DBT variant at a lambda other than the preset's says which."""
    return names[variant] + ("" if at == lam or variant not in DBT_RECIPES else f" at lambda {at:g}")


def _recipe_groups(runs: list[Run], lam: float, variants: tuple[str, ...] = ALL_VARIANTS
                   ) -> list[tuple[str, float, list[Run]]]:
    """(variant, lambda, runs) for the rows of the navigation, seed and speaker tables and the
    plot's lines: every variant, a DBT variant once per lambda it ran at (the preset's first), so a
    sweep's `--lams` runs are tabulated beside the rest, never pooled with them."""
    groups = []
    for v in variants:
        lams = (sorted({r.key.lam for r in runs if r.key.variant == v}, key=lambda at: (at != lam, at))
                if v in DBT_RECIPES else [lam])
        groups += [(v, at, rows) for at in lams if (rows := _select(runs, variant=v, lam=at))]
    return groups


def _nav_table(runs: list[Run], lam: float) -> list[str]:
    head = ("| variant | seeds | " + " | ".join(f"{s} {m}" for s in SPLITS for m in NAV_METRICS)
            + " | minutes | command |")
    lines = [head, "|" + "---|" * (4 + len(SPLITS) * len(NAV_METRICS))]
    for v, at, rows in _recipe_groups(runs, lam):
        cells = [_stat([r.result["navigation"][split][m] for r in rows], 1.0, 2 if m == "NE" else 3)
                 for split in SPLITS for m in NAV_METRICS]
        lines.append(f"| {_named(v, at, lam)} | {len(rows)} | " + " | ".join(cells)
                     + f" | {_stat([r.minutes for r in rows], 1.0, 1)} | {_seed_pattern(rows)} |")
    return lines


def _seed_table(runs: list[Run], lam: float) -> list[str]:
    """val_unseen SR of each run, a column per seed: what the mean ± std of a row is made of."""
    seeds = sorted({r.key.seed for r in runs})
    lines = ["| variant | " + " | ".join(f"seed {s}" for s in seeds) + " | mean ± std |", "|" + "---|" * (2 + len(seeds))]
    for v, at, group in _recipe_groups(runs, lam):
        rows = {r.key.seed: r.sr() for r in group}
        lines.append(f"| {_named(v, at, lam)} | " + " | ".join(f"{rows[s]:.3f}" if s in rows else "-" for s in seeds)
                     + f" | {_stat(list(rows.values()), 1.0, 3)} |")
    return lines


SPEAKER_NAMES = {**{v: r.speaker for v, r in DBT_RECIPES.items()}, "bt": "separate speaker (raw path, GT only)"}
"""The speaker table's labels: each DBT variant's CMS and BT-only's separate speaker."""


def _text_table(runs: list[Run], lam: float) -> list[str]:
    head = ("| speaker | seeds | speaker updates | "
            + " | ".join(f"{s} {name}" for s in SPLITS for _, name, _ in TEXT_METRICS) + " | command |")
    lines = [head, "|" + "---|" * (4 + len(SPLITS) * len(TEXT_METRICS))]
    for v, at, rows in _recipe_groups(runs, lam, tuple(SPEAKER_NAMES)):
        cells = [_stat([r.result["speaker"][s][key] for r in rows], scale, 2)
                 for s in SPLITS for key, _, scale in TEXT_METRICS]
        updates = _stat([r.result.get("speaker_updates", 0) for r in rows], 1.0, 0)
        lines.append(f"| {_named(v, at, lam, SPEAKER_NAMES)} | {len(rows)} | {updates} | " + " | ".join(cells)
                     + f" | {_seed_pattern(rows)} |")
    return lines


def _command_of(run_dir: Path) -> str:
    """The commands that trained a run (its command.txt, written at launch by this script or by
    scripts/train_in_background.sh; the `# commit` lines are provenance, not commands)."""
    path = run_dir / "command.txt"
    lines = [line for line in path.read_text().split("\n")
             if line.strip() and not line.startswith(COMMIT_LINE)] if path.is_file() else []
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


def _epoch_table(runs: list[Run]) -> list[str]:
    lines = ["| CMS | fraction | lambda | seed | epoch | GT paths described | passed SPICE >= lambda | aug labeled | "
             "CMS val_seen SPICE | CMS val_unseen SPICE | aug next epoch | CMT val_seen SR | CMT val_unseen SR |",
             "|" + "---|" * 13]
    for r in [r for v in DBT_RECIPES for r in _select(runs, variant=v)]:
        for e in r.epochs:
            lines.append(f"| {DBT_RECIPES[r.key.variant].cms} | {r.key.fraction:g} | "
                         f"{r.key.lam:g} | {r.key.seed} | {e['epoch']} | "
                         f"{e['gt_generated'] or '-'} | {e['gt_passed'] or '-'} | "
                         f"{e['aug_labeled'] or '-'} | {e['cms_val_seen_SPICE']} | {e['cms_val_unseen_SPICE']} | "
                         f"{'yes' if e['aug_enabled_next'] == '1' else 'no'} | {e['cmt_val_seen_SR']} | "
                         f"{e['cmt_val_unseen_SR']} |")
    return lines


def _lambda_table(runs: list[Run]) -> list[str]:
    """Item 4 of issue 12: how many CMS instructions pass SPICE >= lambda, and the SR it gives."""
    lines = ["| CMS | fraction | lambda | seeds | GT instructions generated per run | passed per run | pass rate | "
             "aug paths labeled per run | val_seen SR | val_unseen SR | command |", "|" + "---|" * 11]
    groups = {(r.key.variant, r.key.fraction, r.key.lam) for r in runs if r.key.variant in DBT_RECIPES}
    for variant, fraction, lam in sorted(groups, key=lambda g: (list(DBT_RECIPES).index(g[0]), g[1], g[2])):
        rows = _select(runs, variant=variant, fraction=fraction, lam=lam)

        def total(r: Run, column: str) -> int:
            return sum(int(e[column] or 0) for e in r.epochs)

        generated = [total(r, "gt_generated") for r in rows]
        passed = [total(r, "gt_passed") for r in rows]
        rate = f"{sum(passed) / sum(generated):.2f}" if sum(generated) else "-"
        lines.append(f"| {DBT_RECIPES[variant].cms} | {fraction:g} | {lam:g} | {len(rows)} | {_stat(generated, 1.0, 0)} | "
                     f"{_stat(passed, 1.0, 0)} | "
                     f"{rate} | {_stat([total(r, 'aug_labeled') for r in rows], 1.0, 0)} | "
                     f"{_stat([r.sr('val_seen') for r in rows], 1.0, 3)} | {_stat([r.sr() for r in rows], 1.0, 3)} | "
                     f"{_seed_pattern(rows)} |")
    return lines


def _aug_labeled(run: Run) -> int:
    """Augmentation paths a run labeled: each DBT epoch labels afresh (epochs.csv), BT-only once
    (its epochs.csv repeats that one pool's size every epoch)."""
    if run.key.variant == "bt":
        return int(run.epochs[1]["aug_labeled"] or 0) if len(run.epochs) > 1 else 0
    return sum(int(e["aug_labeled"] or 0) for e in run.epochs[1:])


def _share_table(runs: list[Run]) -> list[str]:
    """The synthetic share (`--synthetic-share`) of the variants that train on synthetic pairs:
    what chooses it (val_seen) beside what it gives, and what labeling cost; a row per variant,
    fraction, lambda and share (a DBT variant's lambdas are different recipes, never pooled)."""
    lines = ["| variant | fraction | lambda | share | seeds | aug paths labeled per run | duplicate share of the labels | "
             "val_seen SR | val_unseen SR | minutes | command |", "|" + "---|" * 11]
    groups = {(r.key.variant, r.key.fraction, r.key.lam, r.key.share) for r in runs if r.key.variant in SYNTHETIC}
    for variant, fraction, lam, share in sorted(groups, key=lambda g: (SYNTHETIC.index(g[0]), *g[1:])):
        rows = _select(runs, variant=variant, fraction=fraction, lam=lam, share=share)
        labeled = [_aug_labeled(r) for r in rows]
        rates = [d["duplicate_rate"] for r in rows
                 for d in r.result.get("synthetic_instructions", {}).get("labelings", [])]
        duplicates = f"{statistics.fmean(rates):.3f}" if rates else "-"
        gate = f"{lam:g}" if variant in DBT_RECIPES else "-"
        lines.append(f"| {NAMES[variant]} | {fraction:g} | {gate} | {share:g} | {len(rows)} | {_stat(labeled, 1.0, 0)} | "
                     f"{duplicates} | {_stat([r.sr('val_seen') for r in rows], 1.0, 3)} | "
                     f"{_stat([r.sr() for r in rows], 1.0, 3)} | {_stat([r.minutes for r in rows], 1.0, 1)} | "
                     f"{_seed_pattern(rows)} |")
    return lines


PAPER_ORDERINGS = (("dbt", "type2"), ("type2", "type1"), ("bt", "type2"), ("dbt", "bt"), ("dbt", FROZEN),
                   (FROZEN, "type2"), (GT_PATHS, "type2"), (GT_PATHS, "bt"), (GT_PATHS, FROZEN_GT_PATHS),
                   (FROZEN_GT_PATHS, "type2"), (GT_PATHS_CAUSAL, "type2"), (GT_PATHS_CAUSAL, "bt"),
                   (GT_PATHS_CAUSAL, FROZEN_GT_PATHS_CAUSAL), (FROZEN_GT_PATHS_CAUSAL, "type2"),
                   (RAW_GT_PATHS_CAUSAL, "type2"), (RAW_GT_PATHS_CAUSAL, "bt"))
"""(a, b): the paper has a above b (Table 2; mutual training above the frozen o_a)."""
SWITCH_TESTS = ((GT_PATHS, "dbt"), (GT_PATHS_CAUSAL, GT_PATHS), (RAW_GT_PATHS_CAUSAL, FROZEN_GT_PATHS_CAUSAL),
                (INIT_GT_PATHS_CAUSAL, FROZEN_GT_PATHS_CAUSAL), (RAW_GT_PATHS_CAUSAL, INIT_GT_PATHS_CAUSAL))
"""(a, b): this project's switches of the CMS's recipe, a with the switch on; the paper has none."""


def _welch(first: list[float], second: list[float]) -> str:
    """Welch's t-test of two rows' per-seed SRs (unequal variances), where both have a spread:
    whether a difference on the means is more than the seeds' noise."""
    if len(first) < 2 or len(second) < 2 or statistics.stdev(first) + statistics.stdev(second) == 0:
        return ""
    test = stats.ttest_ind(first, second, equal_var=False)
    return f"; Welch's t {test.statistic:.2f}, p {test.pvalue:.3f}"


def _ordering(runs: list[Run], lam: float) -> list[str]:
    """Measured mean val_unseen SR differences for the paper's orderings and this project's
    switches (facts, no verdict text), each DBT variant at every lambda it ran at (the other
    variants have no gate: the preset's)."""
    def sr(v: str, at: float) -> list[float]:
        return [r.sr() for r in _select(runs, variant=v, lam=at if v in DBT_RECIPES else lam)]

    lines = []
    for pairs, claim in ((PAPER_ORDERINGS, "paper: > 0"), (SWITCH_TESTS, "the switch; > 0: it helps")):
        for a, b in pairs:
            for at in sorted({r.key.lam for r in runs if r.key.variant == a} if a in DBT_RECIPES else {lam}):
                first, second = sr(a, at), sr(b, at)
                if first and second:
                    diff = statistics.fmean(first) - statistics.fmean(second)
                    holds = "holds" if diff > 0 else "does not hold"
                    lines.append(f"- {_named(a, at, lam)} vs {_named(b, at, lam)}: val_unseen SR difference {diff:+.3f} "
                                 f"({claim}) -> {holds} on the means (seeds {len(first)} / {len(second)}, "
                                 f"mean ± std {_stat(first, 1.0, 3)} / {_stat(second, 1.0, 3)}"
                                 f"{_welch(first, second)})")
    return lines


def plot_sr_vs_fraction(runs: list[Run], lam: float, path: Path) -> None:
    """val_unseen SR (mean, sample-std error bars over seeds) against the human fraction."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(10, 4.5))
    for v, at, group in _recipe_groups(runs, lam):
        fractions = sorted({r.key.fraction for r in group})
        values = [[r.sr() for r in _select(group, fraction=f)] for f in fractions]
        ax.errorbar(fractions, [statistics.fmean(x) for x in values],
                    yerr=[statistics.stdev(x) if len(x) > 1 else 0.0 for x in values],
                    marker="o", capsize=3, label=_named(v, at, lam))
    ax.set_xscale("log")
    ax.minorticks_off()  # the fractions are the only ticks (a log axis adds unlabeled-looking 2e-1 etc.)
    ticks = sorted({r.key.fraction for r in runs})
    ax.set_xticks(ticks, [f"{t:g}" for t in ticks])
    ax.set_xlabel("fraction of the human train instructions")
    ax.set_ylabel("val_unseen SR")
    ax.set_title(f"mean ± std over seeds; lambda {lam:g} unless a line names another")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))  # outside: the DBT labels are long
    fig.savefig(path, dpi=120, bbox_inches="tight")  # "tight": the title and the outside legend fit
    plt.close(fig)


def _includes_fixes(commit: str) -> bool:
    sha = commit.removesuffix("+dirty")
    return subprocess.run(["git", "-C", str(REPO), "merge-base", "--is-ancestor", FIXES_COMMIT, sha],
                          capture_output=True).returncode == 0


def package_tree(commits: list[str]) -> str | None:
    """The git tree of the package that every commit shares, or None: commits that differ only in
    docs, tests or bench/ train the same recipe. A dirty or unknown commit shares nothing."""
    trees = {subprocess.run(["git", "-C", str(REPO), "rev-parse", "--verify", "-q", f"{c}^{{commit}}:{PACKAGE}"],
                            capture_output=True, text=True).stdout.strip() if not c.endswith("+dirty") else ""
             for c in commits}
    return trees.pop() if len(trees) == 1 and "" not in trees else None


def provenance(runs: list[Run], superseded: list[Path]) -> list[str]:
    """Which code each run trained with (command.txt's `# commit` lines), a note when the runs
    come from different commits, and issue 12's warning when some predate its fixes."""
    by_commit: dict[str, list[Run]] = {}
    for r in runs:
        for commit in dict.fromkeys(r.commits or ["unrecorded"]):
            by_commit.setdefault(commit, []).append(r)
    parts = [f"`{c[:12]}{'+dirty' if c.endswith('+dirty') else ''}` ({len(rs)} run{'s' if len(rs) > 1 else ''})"
             if c != "unrecorded"
             else f"no commit recorded ({len(rs)} run{'s' if len(rs) > 1 else ''}: "
             + ", ".join(r.folder.name for r in rs) + ")"
             for c, rs in sorted(by_commit.items(), key=lambda kv: -len(kv[1]))]
    lines = ["Code of the runs (the git commit at each launch, from the run folder's command.txt): "
             + "; ".join(parts) + "."]
    shared_tree = package_tree(list(by_commit)) if len(by_commit) > 1 else None
    if shared_tree is not None:
        lines += ["", f"The runs come from {len(by_commit)} commits with the same package code (the same git tree "
                  f"`{shared_tree[:12]}` for {PACKAGE}/): one recipe."]
    elif len(by_commit) > 1:
        lines += ["", "**The runs come from different commits** (a resumed run lists each launch's): "
                  "rows can mix recipes; check `git log --oneline A..B -- crossmap_ros/crossmap_ros/train` "
                  "before comparing them."]
    if any(c.endswith("+dirty") for c in by_commit):
        lines += ["", "`+dirty`: launched with uncommitted changes to tracked files."]
    fix_time = subprocess.run(["git", "-C", str(REPO), "show", "-s", "--format=%ct", FIXES_COMMIT],
                              capture_output=True, text=True).stdout.strip()
    old = [r for r in runs if (any(not _includes_fixes(c) for c in r.commits) if r.commits else
                               not fix_time or (r.folder / "results.json").stat().st_mtime < int(fix_time))]
    if old:
        which = "These tables" if len(old) == len(runs) else "Rows with the runs " + ", ".join(
            r.folder.name for r in old)
        lines += ["", PRE_FIX_NOTE.format(which=which, commit=FIXES_COMMIT)]
    if superseded:
        lines += ["", "Superseded by a newer run of the same variant, fraction, lambda and seed (not in the "
                  "tables): " + ", ".join(f"`{p.name}`" for p in superseded) + "."]
    return lines


def _listed(values: list[float]) -> str:
    return " ".join(f"{v:g}" for v in values)


def _aggregate_options(argv: tuple[str, ...]) -> list[str]:
    """The options of a `run` command line that `aggregate` reads too (preset and folders)."""
    kept = ("--config", "--out", "--records", "--doc")
    return [token for i, token in enumerate(argv) if token in kept or (i and argv[i - 1] in kept)]


def how_to(runs: list[Run], config: str) -> list[str]:
    """The commands of the preset's whole study (`STUDIES`) and its CPU time, estimated from the
    runs measured; nothing for a preset without one."""
    if config not in STUDIES:
        return []
    studies = [parse_args(["run", *argv]) for argv in STUDIES[config]]
    plan = [key for study in studies for key in sweep(study)]
    per_variant = {v: statistics.fmean(r.minutes for r in rs) for v in ALL_VARIANTS
                   if (rs := _select(runs, variant=v))}
    known = [per_variant[k.variant] for k in plan if k.variant in per_variant]
    lines = ["## How to run the study", "", "```",
             *(f"nohup .venv/bin/python bench/run_ablations.py run {' '.join(argv)} --deadline HH:MM > ablations.log &"
               for argv in STUDIES[config]),
             f".venv/bin/python bench/run_ablations.py aggregate {' '.join(_aggregate_options(STUDIES[config][0]))}"
             "   # after the last run; rerun `run` to continue", "```", ""]
    sizes = "; ".join(
        f"{len(study.variants)} variants x {len(study.fractions)} fractions x {len(study.seeds)} seeds"
        + (f", plus dbt at lambda {_listed([x for x in study.lams if x != DBT_PRESETS[config].lam])}"
           if study.lams else "") for study in studies)
    if known:
        total = sum(known)
        parallel = studies[0].parallel
        lines.append(
            f"{len(plan)} runs ({sizes}). CPU time estimated from the training minutes per run in the tables "
            "(results.json's train_seconds + speaker_seconds, mean per variant, one core per run; every fraction "
            "has the same update budget, so a run costs about the same at any fraction): about "
            f"{total / 60:.1f} CPU-hours of training"
            + (f" for the {len(known)} runs of measured variants" if len(known) < len(plan) else "")
            + f", {total / 60 / max(1, parallel):.1f} h wall at --parallel {parallel}, plus evaluation "
            "(per epoch and final, not in train_seconds).")
    return lines


def aggregate(args: argparse.Namespace) -> int:
    archive(args)
    every_share, superseded = load_runs(args)
    share = DBT_PRESETS[args.config].synthetic_share
    runs = [r for r in every_share if r.key.share == share]  # the tables' rows: the preset's share
    default = DBT_PRESETS[args.config].lam
    first = next((r for r in runs if r.key.lam == default), runs[0] if runs else None)
    config = json.loads((first.folder / "run.json").read_text()) if first else {}
    dbt_cfg = config.get("dbt_config", {})
    fractions = sorted({r.key.fraction for r in runs}, reverse=True)
    plot = args.doc.with_name(f"{args.doc.stem}_sr_vs_fraction.png")
    doc = [
        "# DBT ablations on the embedded world (Tables 2-3 of the paper, CPU-sized)",
        "",
        *provenance(runs, superseded),
        "",
        f"Generated by `bench/run_ablations.py aggregate` from {_shown(str(args.records))}/*/results.json "
        f"(the record files of the runs in {_shown(str(args.out))}/, kept in git). "
        "Each table row names the command that reproduces it (from the run folders' command.txt; "
        "`$S` runs over the row's seeds).",
        "",
        *how_to(runs, args.config),
        "",
        "Same budget for every variant and fraction: "
        f"{dbt_cfg.get('pretrain_updates')} pre-training + {dbt_cfg.get('epochs')} x "
        f"{dbt_cfg.get('epoch_updates')} fine-tuning CMT updates of {dbt_cfg.get('batch_size')} episodes "
        f"(CMT d={config.get('cmt_config', {}).get('hidden')}, {dbt_cfg.get('model_size')} preset); "
        f"fine-tuning rollouts follow the teacher with probability {dbt_cfg.get('finetune_teacher_mix', 0.0)} "
        f"(DAgger) and add the teacher-forcing loss at weight {dbt_cfg.get('finetune_teacher_weight', 0.0)}; "
        f"max {dbt_cfg.get('max_steps')} steps, lambda = {dbt_cfg.get('lam')} on 0..100 unless a table says "
        f"otherwise. Scores are on fixed subsets ({dbt_cfg.get('final_episodes')} instructions per split for "
        f"navigation, {dbt_cfg.get('final_paths')} paths per split for the speakers, greedy decoding), the same "
        "for all runs; mean ± sample std over seeds. A fraction F < 1 keeps a fixed subset of whole train paths "
        "(the same for every variant and seed, nested across fractions: train/dbt/data.human_subset); the "
        "other train paths join R2R_aug as unlabeled paths for the speaker. SPICE-approx is "
        "`eval.spice_approx`, a SPICE-style scene-graph tuple F-score, NOT official SPICE.",
        "",
    ]
    for fraction in fractions:
        at = _select(runs, fraction=fraction)
        human = next((r.result["human_data"] for r in at if "human_data" in r.result), None)
        size = (f" ({human['kept_instructions']} of {human['train_instructions']} human instructions, "
                f"{human['kept_paths']} paths)" if human else "")
        doc += [f"## Navigation (Table 2), human fraction {fraction:g}{size}", "", *_nav_table(at, default), "",
                f"val_unseen SR per seed (the same {dbt_cfg.get('final_episodes')} instructions at most for every run):", "", *_seed_table(at, default), "",
                "Paper orderings and this project's CMS switches, measured:", "", *_ordering(at, default), "",
                f"## Speaker (Table 3), human fraction {fraction:g}: CMS vs a separately trained speaker", "",
                "BLEU-4 and ROUGE-L x 100, CIDEr as pycocoevalcap (0..10), SPICE-approx on 0..100.", "",
                *_text_table(at, default), ""]
    if runs:
        plot.parent.mkdir(parents=True, exist_ok=True)
        plot_sr_vs_fraction(runs, default, plot)
        doc += ["## SR against the human fraction", "", f"![val_unseen SR against the human fraction]({plot.name})",
                ""]
    if any(r.key.variant in DBT_RECIPES for r in runs):
        doc += ["## The lambda filter (DBT)", "",
                "GT instructions the CMS generated in DBT step (2) over all epochs of a run, how many passed "
                "SPICE-approx >= lambda (those train the CMT), and the SR each lambda gives.", "",
                *_lambda_table(runs), "",
                "## DBT per epoch (epoch 0 = end of mutual pre-training)", "", *_epoch_table(runs), ""]
    if {r.key.share for r in every_share if r.key.variant in SYNTHETIC} - {share}:
        doc += ["## The synthetic share", "",
                f"The tables above are at the preset's share ({share:g} of each fine-tuning batch at most); the "
                "synthetic variants at every share run:", "", *_share_table(every_share), ""]
    if args.speaker_runs:
        paths = json.loads((args.speaker_runs[0] / "run.json").read_text())["speaker_config"]["final_paths"]
        doc += [
            "## Speakers alone for a trained CMT",
            "",
            "`crossmap train --phase speaker` (train/speaker/run.py): the navigator is frozen, only the speaker "
            "trains on ground-truth train paths; the best checkpoint by mean val SPICE-approx is scored on "
            f"{paths} fixed paths per split (greedy). Runs: " + ", ".join(f"`{d}`" for d in args.speaker_runs) + ".",
            "",
            "```", *(_command_of(d) for d in args.speaker_runs),
            ".venv/bin/python bench/run_ablations.py aggregate --speaker-runs "
            + " ".join(_shown(str(d.resolve())) for d in args.speaker_runs), "```", "",
            *_speaker_alone_table(args.speaker_runs),
            "",
        ]
    path = args.doc
    kept = path.read_text().split(MARKER, 1)[1] if path.is_file() and MARKER in path.read_text() else ""
    while kept.lstrip("\n").startswith(MARKER):  # a marker pasted twice
        kept = kept.lstrip("\n")[len(MARKER):]
    path.write_text("\n".join(doc) + "\n" + MARKER + (kept or "\n"))
    print(f"wrote {path}")
    return 0


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("action", choices=("run", "aggregate"))
    parser.add_argument("--world", type=Path, default=REPO / "artifacts" / "world")
    parser.add_argument("--out", type=Path, default=REPO / "artifacts" / "ablations")
    parser.add_argument("--doc", type=Path, default=REPO / "docs" / "RESULTS_DBT.md")
    parser.add_argument("--config", "--dbt-config", dest="config", default="ablation", choices=sorted(DBT_PRESETS),
                        help="DBT preset of every run")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--fractions", type=float, nargs="+", default=[1.0],
                        help="shares of the human train instructions (0 < F <= 1; --human-fraction)")
    parser.add_argument("--lams", type=float, nargs="+", default=[],
                        help="lambdas for the DBT variants besides the preset's (e.g. 0 20 40)")
    parser.add_argument("--shares", type=float, nargs="+", default=[],
                        help="synthetic shares (--synthetic-share) for the variants that train on synthetic pairs "
                             "(default: the preset's); a run at another share than the preset's is named _share<S>")
    parser.add_argument("--lam-fractions", type=float, nargs="+",
                        help="fractions at which the --lams runs train (default: every --fractions)")
    parser.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=ALL_VARIANTS,
                        help="default: the paper's four; the dbt variants name every switch of their CMS: "
                        + "; ".join(f"{v}: {' '.join(r.flags)}" for v, r in DBT_RECIPES.items()))
    parser.add_argument("--records", type=Path, default=REPO / "docs" / "dbt_runs",
                        help="where the runs' record files are kept and read by aggregate (in git)")
    parser.add_argument("--parallel", type=int, default=2, help="runs of this sweep at once (<= 2)")
    parser.add_argument("--deadline", help="UTC HH:MM: runs get only the minutes left")
    parser.add_argument("--speaker-runs", type=Path, nargs="*", default=[],
                        help="aggregate: also tabulate these `crossmap train --phase speaker` run folders")
    parser.add_argument("--min-minutes", type=float, default=6.0,
                        help="do not start a run with fewer minutes than this before --deadline")
    args = parser.parse_args(argv)
    if not all(0.0 < f <= 1.0 for f in args.fractions):
        parser.error("--fractions: need 0 < F <= 1")
    if args.lam_fractions is not None and not set(args.lam_fractions) <= set(args.fractions):
        parser.error("--lam-fractions must be among --fractions")
    return args


def main() -> int:
    args = parse_args()
    if not (args.world / "world.json").is_file() and args.action == "run":
        raise SystemExit(f"no world at {args.world}: crossmap world make --out {args.world}")
    return run_all(args) if args.action == "run" else aggregate(args)


if __name__ == "__main__":
    sys.exit(main())
