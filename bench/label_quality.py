"""The synthetic instructions a DBT or BT-only run trained its CMT on, measured (not a test): why
one run's augmentation helps and another's does not, read off the labels themselves.

    .venv/bin/python bench/label_quality.py --world artifacts/world \
        --navigator crossmap_ros/crossmap_ros/weights/embedded/cmt \
        --run bt=artifacts/study/bt_f0.1_s2 --run dbt=artifacts/study/dbt_gt_causal_f0.1_lam20_s0 [--paths 1000]

Each --run is NAME=RUN_DIR, a `crossmap train --phase dbt` folder; its labels are the augmentation
pool of its last checkpoint (last/run_state.json): BT-only's one labeling, DBT's latest epoch's.
Per run: identical outputs over the whole pool; on a seeded sample of --paths labels,
followability (the --navigator's SR and SPL on them); and, on the labeled paths that are human
train paths a low-resource run withheld (`--human-fraction`), text metrics against the withheld
human instructions and the same navigator's SR on the humans' first instruction (the ceiling).
Those instructions never reach the runs: they only score what the speakers wrote.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np
import torch

from crossmap_ros.eval.rollouts.scoring import NavigatorScorer
from crossmap_ros.eval.speaker_quality import identical_outputs
from crossmap_ros.eval.text_metrics import text_scores
from crossmap_ros.model.describe import PathDescriber
from crossmap_ros.model.hardware import cpu_model_and_flags
from crossmap_ros.world.r2r import Episode
from crossmap_ros.world.world import World

PathKey = tuple[str, tuple[str, ...]]


def labels_of(run_dir: Path) -> list[dict[str, Any]]:
    """The augmentation pool of a run's last checkpoint (clear error when there is none)."""
    path = run_dir / "last" / "run_state.json"
    if not path.is_file():
        raise SystemExit(f"{run_dir}: no last/run_state.json (not a `crossmap train --phase dbt` run folder)")
    pool = json.loads(path.read_text()).get("phase", {}).get("aug_pool", [])
    if not pool:
        raise SystemExit(f"{path}: the augmentation pool is empty (type1/type2, or a DBT run whose gate stayed shut)")
    return pool


def episode_index(world: World) -> dict[PathKey, Episode]:
    """Every path the runs can label, by scan and viewpoints (train paths keep their instructions)."""
    return {(ep.scan, tuple(ep.path)): ep for split in ("aug", "train") if split in world.splits
            for ep in world.split(split)}


def measure(world: World, pool: list[dict[str, Any]], index: dict[PathKey, Episode], scorer: NavigatorScorer,
            paths: int, seed: int, relabel: PathDescriber | None = None) -> dict[str, Any]:
    texts = [p["instruction"] for p in pool]
    episodes = [index[(p["scan"], tuple(p["path"]))] for p in pool]
    rows = np.sort(np.random.default_rng(seed).choice(len(pool), min(paths, len(pool)), replace=False))
    out: dict[str, Any] = {"labels": len(pool), "identical": identical_outputs(texts)["identical_fraction"],
                           "sampled": len(rows),
                           "followability": scorer.score([episodes[i].with_instructions([texts[i]]) for i in rows])}
    human = [i for i in range(len(pool)) if episodes[i].instructions]
    if human:
        keys = [str(i) for i in human]
        out["withheld_human_paths"] = len(human)
        out["text_vs_withheld"] = text_scores({k: texts[i] for k, i in zip(keys, human)},
                                              {k: list(episodes[i].instructions) for k, i in zip(keys, human)})
        out["followability_on_withheld"] = scorer.score([episodes[i].with_instructions([texts[i]]) for i in human])
        out["human_followability_on_withheld"] = scorer.score(
            [episodes[i].with_instructions(episodes[i].instructions[:1]) for i in human])
    if relabel is not None:
        sample = [episodes[i] for i in rows]
        fresh = relabel.describe_episodes(world, sample)
        out["relabeled"] = {"identical": identical_outputs(fresh)["identical_fraction"],
                            "followability": scorer.score([ep.with_instructions([t]) for ep, t in zip(sample, fresh)])}
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--world", type=Path, required=True)
    parser.add_argument("--navigator", type=Path, required=True, help="the follower that scores the labels")
    parser.add_argument("--run", action="append", required=True, metavar="NAME=RUN_DIR")
    parser.add_argument("--paths", type=int, default=1000, help="labels sampled per run for followability")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--relabel", action="store_true", help="also describe the sample with each run's final speaker")
    args = parser.parse_args()
    runs = []
    for spec in args.run:
        name, sep, folder = spec.partition("=")
        if not (sep and name and folder):
            raise SystemExit(f"--run {spec!r}: expected NAME=RUN_DIR")
        runs.append((name, Path(folder)))
    torch.set_num_threads(1)
    world = World.load(args.world)
    index, scorer = episode_index(world), NavigatorScorer(world, args.navigator)
    print(f"# labels of {len(runs)} runs on {args.world}, navigator {args.navigator}, {args.paths} sampled, "
          f"seed {args.seed}; CPU {cpu_model_and_flags()[0]}, one thread")
    for name, folder in runs:
        pool = labels_of(folder)
        relabel = PathDescriber.from_checkpoints(folder / "cmt") if args.relabel else None
        print(json.dumps({"run": name, "folder": str(folder),
                          **measure(world, pool, index, scorer, args.paths, args.seed, relabel)}), flush=True)


if __name__ == "__main__":
    main()
