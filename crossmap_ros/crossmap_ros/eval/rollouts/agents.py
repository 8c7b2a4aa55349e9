"""Evaluation of navigation agents on a split with the reference R2R metrics (eval/nav_metrics).

The learned policy (greedy rollouts) and the two reference agents (random walk, shortest path)
produce R2R-format trajectories through the same NavEnv, and are scored by the same code.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import torch
from torch import nn

from crossmap_ros.eval.nav_metrics import evaluate_trajectories
from crossmap_ros.eval.trajectories import parse_submission
from crossmap_ros.outputs import write_text_atomic
from crossmap_ros.model.precision import autocast, resolve_precision
from crossmap_ros.train.data import InstructionDataset
from crossmap_ros.train.distributed import DistInfo, gather_lists
from crossmap_ros.train.env import STOP, NavEnv
from crossmap_ros.train.rollout import rollout

REFERENCE_AGENTS = ("random", "shortest")
RANDOM_STEPS = 5
"""Moves of the random agent, as the R2R random baseline (random direction, up to 5 steps)."""


def policy_trajectories(
    model: nn.Module, env: NavEnv, data: InstructionDataset, device: torch.device, batch_size: int,
    rows: np.ndarray | None = None, info: DistInfo = DistInfo(),
) -> list[dict]:
    """Greedy rollouts of `model` on `rows` (default all), sharded over ranks, gathered on all."""
    rows = np.arange(len(data)) if rows is None else np.asarray(rows)
    mine = rows[info.rank :: info.world_size]
    was_training = model.training
    model.eval()
    out: list[dict] = []
    for start in range(0, len(mine), batch_size):
        out += rollout(model, env, data, mine[start : start + batch_size], device)[0]
    model.train(was_training)
    return gather_lists(out, info)


def reference_trajectories(agent: str, env: NavEnv, data: InstructionDataset, seed: int = 0) -> list[dict]:
    """Trajectories of the `random` or `shortest` (teacher, an upper bound) agent on all items."""
    if agent not in REFERENCE_AGENTS:
        raise ValueError(f"unknown agent {agent!r}; choose from {REFERENCE_AGENTS}")
    rng = np.random.default_rng(seed)
    env.reset(data.starts(range(len(data))))
    previous = np.full(len(data), -1)
    while not env.done.all():
        if agent == "shortest":
            actions = env.teacher()
        else:
            actions = _random_moves(env, previous, rng) if env.steps < RANDOM_STEPS else np.zeros(len(data), int)
        previous = env.node.copy()
        env.step(actions)
    return env.trajectories()


def _random_moves(env: NavEnv, previous: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """A uniformly random edge per agent, avoiding the node it just came from when it can."""
    t = env.tables
    actions = np.full(len(env.node), STOP)
    for b, node in enumerate(env.node):
        slots = np.flatnonzero(t.cand_mask[node])
        forward = [s for s in slots if t.cand_target[node, s] != previous[b]]
        choice = forward or list(slots)
        if choice:
            actions[b] = 1 + int(rng.choice(choice))
    return actions


def score(world, split: str, trajectories: list[dict]) -> tuple[dict[str, float], list[dict]]:
    """Aggregate and per-episode metrics of R2R-format trajectories on `split` of `world`."""
    summary, results = evaluate_trajectories(world.graphs, world.split(split), parse_submission(trajectories))
    return summary, [r.as_dict() for r in results]


def metrics_path(out: Path) -> Path:
    """Where run_agent_eval writes the metrics of the trajectories it writes to `out`."""
    return out.with_name(out.stem + ".metrics.json")


def run_agent_eval(world_dir: Path, split: str, out: Path, checkpoint: Path | None = None,
                   agent: str | None = None, device: str = "cpu", batch_size: int = 64,
                   max_steps: int | None = None, precision: str = "auto") -> dict[str, float]:
    """Roll out a checkpoint (greedy) or a reference agent on `split`; write trajectories + metrics.

    `out` gets the R2R-format trajectories; `<out stem>.metrics.json` the aggregate and
    per-episode metrics. The checkpoint's training ablation (blanked language, zeroed vision) and
    step limit are applied, so a policy is scored under the inputs it was trained with. The
    metrics file records the precision the rollouts ran in (`precision` resolved on this machine).
    """
    from crossmap_ros.model.contract import InferenceContract
    from crossmap_ros.model.policy_loader import load_policy
    from crossmap_ros.train.training_world import TrainingWorld

    model, contract, lexicon = None, InferenceContract(), None  # a reference agent reads no instruction
    if checkpoint is not None:
        policy = load_policy(checkpoint, device)
        model, contract, lexicon = policy.model, policy.contract, policy.lexicon
    setup = TrainingWorld.load(world_dir, (split,), contract.ablation, contract.max_tokens, lexicon=lexicon)
    world, data = setup.world, setup.data[split]
    env = NavEnv(setup.tables, max_steps or contract.max_steps, blind=contract.blind)
    choice = resolve_precision(precision, device)
    if model is not None:
        choice.announce()
        with autocast(choice.used, device):
            trajectories = policy_trajectories(model, env, data, torch.device(device), batch_size)
    else:
        trajectories = reference_trajectories(agent or "shortest", env, data)
    summary, episodes = score(world, split, trajectories)
    write_text_atomic(out, json.dumps(trajectories))
    report = {"agent": str(checkpoint) if checkpoint else agent, "split": split, "ablation": contract.ablation,
              "precision": choice.to_dict() if model is not None else None, "aggregate": summary, "episodes": episodes}
    write_text_atomic(metrics_path(out), json.dumps(report, indent=1))
    return summary
