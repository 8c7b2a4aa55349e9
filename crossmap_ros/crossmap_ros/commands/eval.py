"""`crossmap eval`: R2R navigation metrics of a trajectory file (R2R submission format), of a
trained checkpoint, or of a reference agent (random walk, shortest path) on a world's split.

Modes are alternatives in one required group (`--trajectories`, `--checkpoint`, `--agent`); each
mode is a `run_*_eval(args)` function, so another mode adds its flag to the group and a dispatch on it.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from crossmap_ros.eval.nav_metrics import evaluate_trajectories
from crossmap_ros.eval.trajectories import index_instructions, load_submission
from crossmap_ros.model.config import PRECISIONS
from crossmap_ros.outputs import check_output_file, write_text_atomic
from crossmap_ros.world.graph import load_scans
from crossmap_ros.world.r2r import load_r2r


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the `eval` parser."""
    parser = subparsers.add_parser(
        "eval", help="navigation metrics (SR, OSR, SPL, nDTW, SDTW, CLS, TL, NE, OE)",
        description="Score trajectories exactly as the reference R2R evaluators; prints the "
                    "aggregate metrics as JSON.")
    parser.add_argument("--connectivity", type=Path,
                        help="folder of <scan>_connectivity.json files (--trajectories mode)")
    parser.add_argument("--split", help="--checkpoint/--agent: a split name of --world (val_unseen, ...)")
    parser.add_argument("--episodes", type=Path,
                        help="--trajectories: the R2R episode file to score against (R2R_<split>.json)")
    mode = parser.add_mutually_exclusive_group(required=True)
    mode.add_argument("--trajectories", type=Path,
                      help='R2R submission file: [{"instr_id", "trajectory": [[vp, heading, elev], ...]}]')
    mode.add_argument("--checkpoint", type=Path, help="policy checkpoint folder (a run's best/); greedy rollouts")
    mode.add_argument("--agent", choices=("random", "shortest"), help="reference agent")
    parser.add_argument("--world", type=Path, help="world directory (--checkpoint and --agent modes)")
    parser.add_argument("--device", default="cpu", help="torch device for --checkpoint")
    parser.add_argument("--precision", default="auto", choices=PRECISIONS,
                        help="--checkpoint: compute precision of the rollouts (auto: bf16 autocast where the "
                             "hardware has bf16 units, else fp32; fp16 CUDA only); recorded in the metrics file")
    parser.add_argument("--out", type=Path,
                        help="--trajectories: the metrics (JSON); --checkpoint/--agent: the trajectories, "
                             "with the metrics beside them in <stem>.metrics.json")
    parser.set_defaults(func=run_eval)


def run_eval(args: argparse.Namespace) -> int:
    """Dispatch on the mode."""
    if args.trajectories is not None:
        if args.split is not None:
            raise ValueError("--split names a split of --world; with --trajectories give the R2R episode "
                             "file as --episodes")
        if args.connectivity is None or args.episodes is None:
            raise ValueError("--trajectories needs --connectivity and --episodes")
        return run_trajectory_eval(args)
    if args.episodes is not None:
        raise ValueError("--episodes is the R2R file of --trajectories; --checkpoint and --agent take --split")
    if args.split is None:
        raise ValueError("--checkpoint and --agent need --split (a split name of --world)")
    return run_agent_eval(args)


def run_agent_eval(args: argparse.Namespace) -> int:
    """Roll out a checkpoint or reference agent on --world's --split; print the aggregate."""
    from crossmap_ros.eval.rollouts.agents import metrics_path
    from crossmap_ros.eval.rollouts.agents import run_agent_eval as evaluate_agent

    if args.world is None or args.out is None:
        raise ValueError("--checkpoint and --agent need --world and --out")
    check_output_file(args.out)
    check_output_file(metrics_path(args.out))
    summary = evaluate_agent(args.world, args.split, args.out, checkpoint=args.checkpoint,
                             agent=args.agent, device=args.device, precision=args.precision)
    print(json.dumps(summary, indent=1))
    return 0


def run_trajectory_eval(args: argparse.Namespace) -> int:
    """Score the trajectory file against the split; print the aggregate, optionally write --out."""
    if args.out is not None:
        check_output_file(args.out)
    episodes = load_r2r(args.episodes)
    trajectories = load_submission(args.trajectories)
    by_instr = index_instructions(episodes)
    scans = sorted({by_instr[i].scan for i in trajectories if i in by_instr})
    graphs = load_scans(args.connectivity, scans)
    summary, results = evaluate_trajectories(graphs, episodes, trajectories)
    print(json.dumps(summary, indent=1))
    if args.out is not None:
        report = {"aggregate": summary, "episodes": [r.as_dict() for r in results]}
        write_text_atomic(args.out, json.dumps(report, indent=1))
    return 0
