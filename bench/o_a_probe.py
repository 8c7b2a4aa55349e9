"""What a CMT's o_a keeps of a path's moves, measured (not a test): why a CMS reading o_a writes
worse labels than a speaker reading the raw action tokens.

    .venv/bin/python bench/o_a_probe.py --world artifacts/world \
        --cmt type2=artifacts/study/type2_f0.1_s0/cmt \
        --cmt dbt_mutual=artifacts/study/dbt_gt_causal_f0.1_lam20_s0/cmt [--fit-paths 2000]

Each path of the world is turned into its action tokens as the speaker reads them
(`model.describe.path_action_tokens`, the path's own start heading) and into each --cmt's o_a
(`CrossMapTransformer.action_features`). A ridge probe per target is fitted on train paths and
scored (R^2, pooled over the target's dimensions) on val_unseen paths, other houses:
  move angles     the move's own [cos th, sin th, cos ph, sin ph, rho], th relative to the heading
                  before it: the left / right / up / down a speaker has to put into words
  turn side       sin th alone: left against right
  move view       the F-d view feature toward the move: what the robot sees where it goes
  previous move   the move before's angles, read from o_a(t): what the causal layer carries along
The raw tokens are probed too (row "raw_actions"): the upper bound of what a speaker on them can
read of each step, and, for the previous move, a reference for what o_a adds.
With --moved-to NAME (one of the --cmt names, e.g. a run's final CMT beside its earlier
checkpoints) each CMT's o_a is also compared with NAME's on the same val_unseen steps: how far the
speaker's input moved (mean ||o_a - o_a_NAME|| / ||o_a_NAME||) and how much of NAME's o_a a ridge
read-out of this o_a, fitted on the train paths, gives back (R^2).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch

from crossmap_ros.model.checkpoint import load_model
from crossmap_ros.model.cmt import CrossMapTransformer
from crossmap_ros.model.describe import path_action_tokens
from crossmap_ros.model.hardware import cpu_model_and_flags
from crossmap_ros.world.geometry import EDGE_ANGLE_DIM
from crossmap_ros.world.r2r import Episode
from crossmap_ros.world.world import World

RIDGE = 1.0
"""Ridge penalty on standardised inputs: fixed, never chosen on the val_unseen score."""


def unique_paths(episodes: list[Episode]) -> list[Episode]:
    """One episode per distinct path (several instructions share a path)."""
    seen: dict[tuple[str, tuple[str, ...]], Episode] = {}
    for ep in episodes:
        seen.setdefault((ep.scan, tuple(ep.path)), ep)
    return list(seen.values())


def path_tokens(world: World, episodes: list[Episode]) -> list[np.ndarray]:
    return [path_action_tokens(world.graphs[ep.scan], world.features, ep.path, ep.heading) for ep in episodes]


def o_a_of(cmt: CrossMapTransformer, tokens: list[np.ndarray]) -> list[np.ndarray]:
    """o_a (T, D) of each path, in eval mode, float32, one padded batch of 64 paths at a time."""
    out: list[np.ndarray] = []
    for start in range(0, len(tokens), 64):
        chunk = tokens[start:start + 64]
        longest = max(len(t) for t in chunk)
        x = torch.zeros(len(chunk), longest, chunk[0].shape[1])
        mask = torch.zeros(len(chunk), longest)
        for i, t in enumerate(chunk):
            x[i, :len(t)], mask[i, :len(t)] = torch.from_numpy(t), 1.0
        o_a = cmt.action_features(x, mask).float().numpy()
        out += [o_a[i, :len(t)] for i, t in enumerate(chunk)]
    return out


def step_rows(inputs: list[np.ndarray], tokens: list[np.ndarray], feature_dim: int) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Per target: (inputs at the steps that have it, the target there). Step 0 is the start (no move)."""
    angles = slice(feature_dim, feature_dim + EDGE_ANGLE_DIM)
    pairs = {"move angles": [], "turn side": [], "move view": [], "previous move": []}
    for x, tok in zip(inputs, tokens):
        for t in range(1, len(tok)):
            pairs["move angles"].append((x[t], tok[t, angles]))
            pairs["turn side"].append((x[t], tok[t, feature_dim + 1:feature_dim + 2]))
            pairs["move view"].append((x[t], tok[t, :feature_dim]))
            if t >= 2:
                pairs["previous move"].append((x[t], tok[t - 1, angles]))
    return {name: (np.stack([p[0] for p in rows]), np.stack([p[1] for p in rows])) for name, rows in pairs.items()}


def ridge_r2(fit: tuple[np.ndarray, np.ndarray], score: tuple[np.ndarray, np.ndarray]) -> float:
    """R^2 on `score` of a ridge fitted on `fit` (inputs standardised by the fit's statistics),
    pooled over target dimensions: 1 - total squared error / total variance around the fit's mean."""
    (x, y), (xs, ys) = fit, score
    mean, std = x.mean(0), x.std(0) + 1e-6
    design = np.hstack([(x - mean) / std, np.ones((len(x), 1))])
    penalty = RIDGE * np.eye(design.shape[1])
    penalty[-1, -1] = 0.0  # the intercept is not shrunk
    weights = np.linalg.solve(design.T @ design + penalty, design.T @ y)
    pred = np.hstack([(xs - mean) / std, np.ones((len(xs), 1))]) @ weights
    return float(1.0 - ((ys - pred) ** 2).sum() / ((ys - y.mean(0)) ** 2).sum())


def probe(fit_inputs: list[np.ndarray], fit_tokens: list[np.ndarray], score_inputs: list[np.ndarray],
          score_tokens: list[np.ndarray], feature_dim: int) -> dict[str, float]:
    fit, score = step_rows(fit_inputs, fit_tokens, feature_dim), step_rows(score_inputs, score_tokens, feature_dim)
    return {name: round(ridge_r2(fit[name], score[name]), 3) for name in fit}


def moved(inputs: list[np.ndarray], reference: list[np.ndarray]) -> float:
    """Mean over every path step of ||input - reference|| / ||reference||."""
    a, b = np.concatenate(inputs), np.concatenate(reference)
    return float(np.mean(np.linalg.norm(a - b, axis=1) / np.maximum(np.linalg.norm(b, axis=1), 1e-9)))


def named_cmt(text: str) -> tuple[str, Path]:
    """NAME=CMT_DIR of --cmt (argparse names the option and the value when it is malformed)."""
    name, sep, folder = text.partition("=")
    if not (sep and name and folder):
        raise argparse.ArgumentTypeError(f"{text!r}: expected NAME=CMT_DIR")
    return name, Path(folder)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--world", type=Path, required=True)
    parser.add_argument("--cmt", type=named_cmt, action="append", required=True, metavar="NAME=CMT_DIR")
    parser.add_argument("--fit-paths", type=int, default=2000, help="train paths the probes are fitted on")
    parser.add_argument("--seed", type=int, default=0, help="draws the fit paths")
    parser.add_argument("--moved-to", metavar="NAME", help="also compare each o_a with this --cmt's")
    args = parser.parse_args()
    names = [name for name, _ in args.cmt]
    if args.moved_to is not None and args.moved_to not in names:
        parser.error(f"--moved-to {args.moved_to!r} is none of the --cmt names ({', '.join(names)})")
    torch.set_num_threads(1)
    world = World.load(args.world)
    train = unique_paths(world.split("train"))
    rows = np.random.default_rng(args.seed).permutation(len(train))[:args.fit_paths]
    fit_eps, score_eps = [train[i] for i in sorted(rows)], unique_paths(world.split("val_unseen"))
    fit_tok, score_tok = path_tokens(world, fit_eps), path_tokens(world, score_eps)
    f = world.features.feature_dim
    print(f"# o_a probes on {args.world}: ridge {RIDGE} fitted on {len(fit_eps)} train paths (seed {args.seed}), "
          f"R^2 on {len(score_eps)} val_unseen paths; CPU {cpu_model_and_flags()[0]}, one thread")
    print(json.dumps({"features": "raw_actions", **probe(fit_tok, fit_tok, score_tok, score_tok, f)}), flush=True)
    o_a: dict[str, tuple[list[np.ndarray], list[np.ndarray]]] = {}
    for name, folder in args.cmt:
        cmt = load_model(folder)
        if not isinstance(cmt, CrossMapTransformer):
            raise SystemExit(f"--cmt {name}={folder}: not a CMT checkpoint (it has no o_a)")
        o_a[name] = o_a_of(cmt, fit_tok), o_a_of(cmt, score_tok)
    for name, folder in args.cmt:
        fit_o_a, score_o_a = o_a[name]
        result = probe(fit_o_a, fit_tok, score_o_a, score_tok, f)
        if args.moved_to is not None:
            ref_fit, ref_score = o_a[args.moved_to]
            result["moved"] = round(moved(score_o_a, ref_score), 3)
            result["read-out R^2"] = round(ridge_r2((np.concatenate(fit_o_a), np.concatenate(ref_fit)),
                                                    (np.concatenate(score_o_a), np.concatenate(ref_score))), 3)
        print(json.dumps({"features": "o_a", "cmt": name, "folder": str(folder), **result}), flush=True)


if __name__ == "__main__":
    main()
